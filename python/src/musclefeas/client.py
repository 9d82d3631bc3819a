"""A small client of the musclefeas HTTP service (docs/api.md).

>>> c = Client("http://127.0.0.1:8080")
>>> model = c.post_model("leg.json")                  # or a dict
>>> job = c.submit("vectormap", model=model["id"], directions={"fibonacci": 500})
>>> job = c.wait(job)                                  # a tqdm progress bar
>>> res = c.result(job)                                # numbers as numpy arrays
>>> res["max_force"].max()

Every error response (RFC 9457 problem+json) is raised as ProblemError with its
detail and field errors; a job that ends failed or cancelled as JobFailed.
"""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterable, Mapping
from typing import Any, Union

import numpy as np
from tqdm import tqdm

#: A job as the service returns it (a dict with ``id``), or its id.
JobRef = Union[Mapping[str, Any], str]
#: A model or motion: a dict, or the path of a file.
Document = Union[Mapping[str, Any], str, "os.PathLike[str]"]


class ProblemError(Exception):
    """An HTTP error answer: ``status``, ``title``, ``detail`` and ``errors``
    (a list of {"path", "message"}, the JSON Pointer of each faulty field)."""

    status: int
    problem: dict[str, Any]
    title: str
    detail: str
    errors: list[dict[str, Any]]

    def __init__(self, status: int, problem: dict[str, Any]) -> None:
        self.status = status
        self.problem = problem
        self.title = problem.get("title", "")
        self.detail = problem.get("detail", "")
        self.errors = problem.get("errors") or []
        lines = [f"{status} {self.title}: {self.detail}"]
        lines += [f"  {e.get('path')}: {e.get('message')}" for e in self.errors]
        super().__init__("\n".join(lines))

    def paths(self) -> list[str | None]:
        """The paths of the field errors (JSON Pointers such as
        ``/moment_arms/3/17``, or ``?name`` for a query parameter)."""
        return [e.get("path") for e in self.errors]


class JobFailed(Exception):
    """A job that ended ``failed`` or ``cancelled``; ``job`` is its last state."""

    job: dict[str, Any]

    def __init__(self, job: dict[str, Any]) -> None:
        self.job = job
        super().__init__(f"job {job.get('id')} {job.get('status')}: {job.get('error')}")


def arrays(v: Any) -> Any:
    """``v`` with every non-empty rectangular list of numbers (null: NaN) as a
    float numpy array; other values unchanged."""
    if isinstance(v, dict):
        return {k: arrays(x) for k, x in v.items()}
    if isinstance(v, list):
        if v and _numeric(v):
            try:
                return np.array(v, dtype=float)
            except ValueError:  # ragged
                pass
        return [arrays(x) for x in v]
    return v


def _numeric(v: Any) -> bool:
    if isinstance(v, list):
        return all(_numeric(x) for x in v)
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))


def read_npz_table(data: bytes) -> dict[str, np.ndarray]:
    """{column: 1-D array} from the service's NPZ: the float64 table ``data``
    (rows x columns) and its column names ``columns``."""
    import io

    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        a, names = z["data"], [str(n) for n in z["columns"]]
    if a.ndim != 2 or a.shape[1] != len(names):
        raise ValueError(f"NPZ table of shape {a.shape} does not match {len(names)} column names")
    return {n: a[:, i].copy() for i, n in enumerate(names)}


class Client:
    """The service at ``base_url`` (e.g. ``http://127.0.0.1:8080``), with a
    bearer ``token`` when the service requires one."""

    base_url: str
    token: str | None
    timeout: float

    def __init__(self, base_url: str, token: str | None = None, timeout: float = 60.0) -> None:
        """``timeout`` is each HTTP request's, in seconds (a long poll of
        :meth:`job` waits at most 30 s of it)."""
        self.base_url = base_url.rstrip("/")
        self.token = token
        self.timeout = timeout

    # HTTP ------------------------------------------------------------------

    def _request(
        self,
        method: str,
        path: str,
        body: bytes | None = None,
        content_type: str | None = None,
        query: Mapping[str, Any] | None = None,
    ) -> tuple[int, Any, bytes]:
        url = self.base_url + path
        if query:
            url += "?" + urllib.parse.urlencode({k: v for k, v in query.items() if v is not None})
        headers = {}
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        if content_type:
            headers["Content-Type"] = content_type
        req = urllib.request.Request(url, data=body, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as r:
                return r.status, r.headers, r.read()
        except urllib.error.HTTPError as e:
            data = e.read()
            try:
                problem = json.loads(data)
            except ValueError:
                problem = {"title": e.reason, "detail": data.decode("utf-8", "replace")}
            raise ProblemError(e.code, problem) from None

    def _json(self, method: str, path: str, doc: Any = None, query: Mapping[str, Any] | None = None) -> dict[str, Any]:
        body = None if doc is None else json.dumps(doc).encode()
        _, _, data = self._request(method, path, body, "application/json" if body else None, query)
        return json.loads(data)

    # Inputs ----------------------------------------------------------------

    def post_model(self, model: Document) -> dict[str, Any]:
        """Stores a model (a dict, or the path of a JSON file; format: docs/FORMAT.md);
        returns the service's answer ({"id", "name", "dofs", "muscles", ...}).
        Posting the same content again returns the same id."""
        if isinstance(model, (str, os.PathLike)):
            with open(model, "rb") as f:
                return json.loads(self._request("POST", "/v1/models", f.read(), "application/json")[2])
        return self._json("POST", "/v1/models", model)

    def post_motion(self, motion: Document) -> dict[str, Any]:
        """Stores a motion: a dict, a JSON file, or an OpenSim ``.mot``/``.sto``
        file (sent as text); returns the service's answer ({"id", ...})."""
        return self._post_document("/v1/motions", motion)

    def post_task(self, task: Document) -> dict[str, Any]:
        """Stores a task (the generalized forces a motion must produce): a dict,
        a JSON file, or OpenSim's inverse-dynamics ``.sto`` (sent as text);
        returns the service's answer ({"id", ...})."""
        return self._post_document("/v1/tasks", task)

    def _post_document(self, path: str, doc: Document) -> dict[str, Any]:
        """POSTs a dict as JSON, or a file: ``.mot``/``.sto`` as text, else JSON."""
        if isinstance(doc, (str, os.PathLike)):
            with open(doc, "rb") as f:
                data = f.read()
            opensim_text = str(doc).lower().endswith((".mot", ".sto"))
            ctype = "text/plain" if opensim_text else "application/json"
            return json.loads(self._request("POST", path, data, ctype)[2])
        return self._json("POST", path, doc)

    # Jobs ------------------------------------------------------------------

    def submit(self, kind: str, **params: Any) -> dict[str, Any]:
        """Submits a job of ``kind`` (``vectormap``, ``fiber_velocity``, ...) with
        its ``params`` (docs/guide.md); returns the job ({"id", "status", ...}).
        An identical request returns the same job, succeeded if it ran before."""
        return self._json("POST", "/v1/jobs", {"kind": kind, **params})

    def job(self, job: JobRef, wait: float | None = None) -> dict[str, Any]:
        """The state of a job (a job dict or an id): at once, or with ``wait``
        seconds (at most 30) as soon as it ends or when the wait is over."""
        return self._json("GET", f"/v1/jobs/{_id(job)}", query={"wait": wait})

    def cancel(self, job: JobRef) -> dict[str, Any]:
        """Cancels a queued or running job (a finished one stays as it is);
        returns its state."""
        return self._json("DELETE", f"/v1/jobs/{_id(job)}")

    def wait(
        self, job: JobRef, timeout: float | None = None, progress: bool = True, poll_s: float = 0.2
    ) -> dict[str, Any]:
        """Waits until the job ends, showing a tqdm progress bar (``progress``,
        updated every ``poll_s`` seconds; each request is a long poll that
        answers as soon as the job ends); returns the succeeded job, raises
        JobFailed if it failed or was cancelled and TimeoutError after
        ``timeout`` seconds."""
        start = time.monotonic()
        state = self.job(job)
        bar = tqdm(
            total=None, desc=f"{state.get('kind', 'job')} {_id(job)}", disable=not progress, unit="step", leave=False
        )
        try:
            while True:
                p = state.get("progress") or {}
                if p.get("total"):
                    bar.total = p["total"]
                    bar.n = p.get("done", 0)
                    bar.refresh()
                if state["status"] == "succeeded":
                    return state
                if state["status"] in ("failed", "cancelled"):
                    raise JobFailed(state)
                if timeout is not None and time.monotonic() - start > timeout:
                    raise TimeoutError(f"job {_id(job)} still {state['status']} after {timeout} s")
                wait = poll_s
                if timeout is not None:
                    wait = max(0.0, min(wait, timeout - (time.monotonic() - start)))
                state = self.job(job, wait=min(wait, 30.0))
        finally:
            bar.close()

    def result(
        self, job: JobRef, muscles: str | Iterable[str] | None = None, alphas: str | Iterable[float] | None = None
    ) -> dict[str, Any]:
        """A succeeded job's result (JSON form, narrowed to ``muscles`` and
        ``alphas`` when given) with its numbers as numpy arrays."""
        q = {"muscles": _csv(muscles), "alphas": _csv(alphas)}
        _, _, data = self._request("GET", f"/v1/jobs/{_id(job)}/result", query=q)
        return arrays(json.loads(data))

    def table(
        self, job: JobRef, muscles: str | Iterable[str] | None = None, alphas: str | Iterable[float] | None = None
    ) -> dict[str, np.ndarray]:
        """A result's table from its NPZ form (every kind with a table form:
        vectormap, vectormap_stats, fiber_velocity, activation_samples):
        {column: 1-D array}, columns as the service names them (x, y, z,
        lat_deg, lon_deg, max_force, lower_<muscle>_<alpha>, ...)."""
        q = {"format": "npz", "muscles": _csv(muscles), "alphas": _csv(alphas)}
        _, _, data = self._request("GET", f"/v1/jobs/{_id(job)}/result", query=q)
        return read_npz_table(data)

    def figure(self, job: JobRef, name: str, **params: Any) -> bytes:
        """A figure of a succeeded job as bytes: ``name`` like ``max_force.png``
        or ``bounds.svg``, ``params`` its query (muscle=, alpha=, width=, ...)."""
        return self._request("GET", f"/v1/jobs/{_id(job)}/figures/{name}", query=params)[2]

    def run(self, kind: str, progress: bool = True, timeout: float | None = None, **params: Any) -> dict[str, Any]:
        """:meth:`submit`, :meth:`wait` and :meth:`result` in one call: the
        result of a job of ``kind`` with ``params``."""
        job = self.wait(self.submit(kind, **params), timeout=timeout, progress=progress)
        return self.result(job)


def _id(job: JobRef) -> str:
    return str(job["id"]) if isinstance(job, Mapping) else str(job)


def _csv(v: str | Iterable[Any] | None) -> str | None:
    if v is None:
        return None
    return v if isinstance(v, str) else ",".join(str(x) for x in v)
