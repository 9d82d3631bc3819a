"""musclefeas.Client end to end against the real server: models and motions
in each accepted form, a job with its progress, results as numpy arrays (the
JSON form and the NPY table agree), figures, and problems as exceptions."""

import json

import numpy as np
import pytest
from conftest import ARM26_MOT

from musclefeas import JobFailed, ProblemError


def test_inputs_jobs_and_results(client, gait_leg_model, tmp_path):
    path = tmp_path / "leg.json"
    path.write_text(json.dumps(gait_leg_model))
    a = client.post_model(gait_leg_model)
    b = client.post_model(str(path))
    assert a["id"] == b["id"] and a["n_dofs"] == 7 and a["n_muscles"] == 43

    job = client.submit(
        "vectormap", model=a["id"], directions={"fibonacci": 64}, alphas=[0.5, 1.0], muscles=["soleus_r"]
    )
    done = client.wait(job, progress=True)
    assert done["status"] == "succeeded" and done["progress"]["done"] == done["progress"]["total"]
    res = client.result(done)
    assert isinstance(res["max_force"], np.ndarray) and res["max_force"].shape == (64,)
    assert res["directions"].shape == (64, 3)
    assert res["bounds"]["soleus_r"]["lower"].shape == (2, 64)
    table = client.table(done)
    assert list(table)[:6] == ["x", "y", "z", "lat_deg", "lon_deg", "max_force"]
    np.testing.assert_array_equal(table["max_force"], res["max_force"])
    np.testing.assert_array_equal(np.column_stack([table["x"], table["y"], table["z"]]), res["directions"])
    np.testing.assert_array_equal(table["upper_soleus_r_0.5"], res["bounds"]["soleus_r"]["upper"][0])
    narrowed = client.result(done, muscles=["soleus_r"], alphas=[1.0])
    assert narrowed["bounds"]["soleus_r"]["upper"].shape == (1, 64)
    png = client.figure(done, "max_force.png", width=400)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_motions_from_a_mot_file_and_a_dict(client):
    mot = client.post_motion(ARM26_MOT)
    assert mot["n_postures"] == 121
    stored = client._json("GET", f"/v1/motions/{mot['id']}")
    again = client.post_motion({k: v for k, v in stored.items() if k != "id"})
    assert again["id"] == mot["id"]


def test_problems_are_raised_with_their_field_errors(client, gait_leg_model):
    bad = json.loads(json.dumps(gait_leg_model))
    bad["muscles"][3]["max_isometric_force"] = -1
    with pytest.raises(ProblemError) as e:
        client.post_model(bad)
    assert e.value.status == 422
    assert "/muscles/3/max_isometric_force" in e.value.paths()
    assert "/muscles/3/max_isometric_force" in str(e.value)
    with pytest.raises(ProblemError) as e:
        client.job("j_doesnotexist")
    assert e.value.status == 404
    with pytest.raises(ProblemError) as e:
        client.submit("vectormap", model="m_doesnotexist", directions={"fibonacci": 10})
    assert e.value.status in (404, 422) and e.value.detail


def test_a_cancelled_job_raises_job_failed(client, gait_leg_model):
    model = client.post_model(gait_leg_model)
    job = client.submit("vectormap", model=model["id"], directions={"fibonacci": 20000}, alphas=[0.9])
    client.cancel(job)
    with pytest.raises(JobFailed) as e:
        client.wait(job, progress=False, timeout=120)
    assert e.value.job["status"] == "cancelled"
