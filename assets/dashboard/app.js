// The dashboard's entry point: wires the panels together.

import { say } from './api.js';
import { refreshInputs, upload } from './inputs.js';
import { initForm, refreshJobs, renderFields } from './jobs.js';
import { showJob } from './views.js';

const fail = (e) => say(e.message, true);
const onView = (job) => showJob(job);

async function main() {
  initForm(() => refreshJobs(onView).catch(fail));
  await refreshInputs(renderFields);
  document.getElementById('input-file').onchange = (e) => {
    const f = e.target.files[0];
    if (f) upload(f, renderFields).catch(fail);
    e.target.value = '';
  };
  await refreshJobs(onView);
  say('ready');
}

main().catch(fail);
