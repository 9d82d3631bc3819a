// The dashboard's entry point: wires the panels together, and the token field.

import { say, setToken, token } from './api.js';
import { refreshInputs, upload } from './inputs.js';
import { initForm, refreshJobs, renderFields } from './jobs.js';
import { onJobsChanged, showJob } from './views.js';

const fail = (e) => say(e.message, true);
const onView = (job) => showJob(job);
const reloadJobs = () => refreshJobs(onView).catch(fail);

/** Loads the lists (again after a new token). */
async function load() {
  await refreshInputs(renderFields);
  await refreshJobs(onView);
  document.getElementById('auth-prompt').hidden = true;
  say('ready');
}

async function main() {
  const field = document.getElementById('token');
  field.value = token();
  document.getElementById('token-form').onsubmit = (ev) => {
    ev.preventDefault();
    setToken(field.value.trim());
    say(field.value.trim() ? 'token stored' : 'token cleared (anonymous)');
    load().catch(fail);
  };
  initForm(reloadJobs);
  onJobsChanged(reloadJobs);
  document.getElementById('input-file').onchange = (e) => {
    const f = e.target.files[0];
    if (f) upload(f, renderFields).catch(fail);
    e.target.value = '';
  };
  await load();
}

main().catch(fail);
