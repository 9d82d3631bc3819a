"""Shared fixtures: the real OpenSim files of ../shared/opensim (or
$MUSCLEFEAS_OPENSIM) and, for the tests that talk to the service, a running
server at $MUSCLEFEAS_URL (``cargo test --release --test integration opensim::`` starts one
and runs this suite)."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
OPENSIM_DIR = pathlib.Path(os.environ.get("MUSCLEFEAS_OPENSIM", REPO.parent / "shared" / "opensim"))

GAIT = str(OPENSIM_DIR / "gait2392_thelen2003muscle.osim")
LEG6 = str(OPENSIM_DIR / "leg6dof9musc.osim")
ARM26 = str(OPENSIM_DIR / "arm26.osim")
WALK = str(OPENSIM_DIR / "subject01_walk1_ik.mot")
ARM26_MOT = str(OPENSIM_DIR / "arm26_InverseKinematics.mot")

RIGHT_LEG = [
    "hip_flexion_r",
    "hip_adduction_r",
    "hip_rotation_r",
    "knee_angle_r",
    "ankle_angle_r",
    "subtalar_angle_r",
    "mtp_angle_r",
]


@pytest.fixture(scope="session")
def server_url():
    url = os.environ.get("MUSCLEFEAS_URL")
    if not url:
        pytest.fail(
            "MUSCLEFEAS_URL is not set: run `cargo test --release --test integration opensim::`, "
            "or start `musclefeas serve` and set MUSCLEFEAS_URL"
        )
    return url


@pytest.fixture(scope="session")
def client(server_url):
    from musclefeas import Client

    return Client(server_url)


@pytest.fixture(scope="session")
def gait():
    from musclefeas.convert import load

    return load(GAIT)


@pytest.fixture(scope="session")
def gait_leg_model(gait):
    """The right leg of gait2392 at a mid-stance-like posture, endpoint the calcaneus."""
    from musclefeas.convert import convert_model

    return convert_model(
        gait,
        RIGHT_LEG,
        "calcn_r",
        posture={"hip_flexion_r": 20, "knee_angle_r": -30, "ankle_angle_r": 10},
        name="gait2392-right-leg",
    )
