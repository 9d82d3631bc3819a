// The dashboard's entry point: wires the panels together, the token field,
// and reopens the view named in the URL (#job=… or #compare=a,b) after a reload.

import { api, say, setToken, token } from "./api.js";
import { refreshInputs, upload } from "./inputs.js";
import { initForm, refreshJobs, renderFields } from "./jobs.js";
import { loadKinds } from "./kinds.js";
import { onJobsChanged, readHash, showComparison, showJob } from "./views.js";

const fail = (e) => say(e.message, true);
const onView = (job) => showJob(job);
const onCompare = (a, b) => showComparison(a, b);
const reloadJobs = () => refreshJobs(onView, onCompare).catch(fail);

/** Reopens the view of the URL's fragment, if any. */
async function restore() {
  const h = readHash();
  if (h.job) await showJob(await api(`/v1/jobs/${encodeURIComponent(h.job)}`), h);
  else if (h.compare) {
    const [a, b] = h.compare.split(",");
    await showComparison(
      await api(`/v1/jobs/${encodeURIComponent(a)}`),
      await api(`/v1/jobs/${encodeURIComponent(b)}`),
    );
  }
}

/** Loads the lists (again after a new token). */
async function load() {
  await loadKinds();
  await refreshInputs(renderFields);
  await refreshJobs(onView, onCompare);
  document.getElementById("auth-prompt").hidden = true;
  say("ready");
  await restore().catch((e) => say(`cannot reopen the view in the URL: ${e.message}`, true));
}

async function main() {
  const field = document.getElementById("token");
  field.value = token();
  document.getElementById("token-form").onsubmit = (ev) => {
    ev.preventDefault();
    setToken(field.value.trim());
    say(field.value.trim() ? "token stored" : "token cleared (anonymous)");
    load().catch(fail);
  };
  initForm(reloadJobs);
  onJobsChanged(reloadJobs);
  // A pasted or edited link (#job=…) opens its view without a reload.
  window.addEventListener("hashchange", () => restore().catch(fail));
  document.getElementById("input-file").onchange = (e) => {
    const f = e.target.files[0];
    if (f) upload(f, renderFields).catch(fail);
    e.target.value = "";
  };
  await load();
}

main().catch(fail);
