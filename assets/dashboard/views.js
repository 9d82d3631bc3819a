// Opens a result view: picks the view of the job's kind, shows a loading
// state while it fetches and draws, scrolls it into sight, and keeps the URL
// (#job=…&muscle=…) in step so a reload reopens the same view.

import { say } from "./api.js";
import { describeJob } from "./jobs.js";
import { monteCarloView } from "./montecarlo.js";
import { motionFeasibilityView } from "./motion.js";
import { motionVectormapView } from "./motionmap.js";
import { optimumView } from "./optimum.js";
import { $, loading } from "./panel.js";
import { polytopeView } from "./polytope.js";
import { samplesView } from "./samples.js";
import { compareView, statsView } from "./stats.js";
import { velocityView } from "./velocity.js";
import { vectormapView } from "./vectormap.js";

const VIEWS = {
  vectormap: vectormapView,
  vectormap_stats: statsView,
  polytope: polytopeView,
  fiber_velocity: velocityView,
  force_monte_carlo: monteCarloView,
  optimum: optimumView,
  activation_samples: samplesView,
  motion_feasibility: motionFeasibilityView,
  motion_vectormap: motionVectormapView,
};

/** Called when the dashboard submits a job of its own (app.js refreshes the list). */
let jobsChanged = () => {};
export function onJobsChanged(f) {
  jobsChanged = f;
}

/** The view state in the URL's fragment. */
export const readHash = () => Object.fromEntries(new URLSearchParams(location.hash.slice(1)));
function setHash(state) {
  const h = new URLSearchParams(
    Object.entries(state).filter(([, v]) => v !== undefined && v !== null && v !== ""),
  ).toString();
  if (location.hash.slice(1) !== h) history.replaceState(null, "", `#${h}`);
}

/** Runs `work(body)` in the view panel with a loading state; `title` heads it
 *  and is told in the status line once drawn. */
async function open(title, work) {
  $("view").hidden = false;
  $("view-title").textContent = title;
  const body = $("view-body");
  body.innerHTML = "";
  delete $("view").dataset.renderMs;
  $("view").scrollIntoView({ block: "start", behavior: "instant" });
  const t0 = performance.now();
  try {
    await loading($("view"), () => work(body));
    // Drawing the view (and the job list above it) moves it: bring its top
    // into sight again once drawn, and say so in the status line.
    $("view").scrollIntoView({ block: "start", behavior: "instant" });
    say(`${title}: view opened`);
    $("view").dataset.renderMs = String(Math.round(performance.now() - t0));
  } catch (e) {
    say(`cannot show the result: ${e.message}`, true);
  }
}

/** Shows a succeeded job (`hash`: view state to restore, e.g. after a reload). */
export function showJob(job, hash = {}) {
  const view = VIEWS[job.kind];
  if (!view) {
    say(`no view for ${job.kind} yet`, true);
    return Promise.resolve();
  }
  setHash({ job: job.id });
  // Titled by what the job computed; the id last (a job list row's key).
  const what = describeJob(job);
  return open(`${job.kind}${what ? `: ${what}` : ""} · ${job.id}`, (body) =>
    view(job, body, hash, setHash, jobsChanged),
  );
}

/** Compares two vectormap jobs. */
export function showComparison(a, b) {
  setHash({ compare: `${a.id},${b.id}` });
  // Titled by what the two jobs computed; their ids last (B's: the list row's key).
  return open(
    `compare A: ${describeJob(a)} with B: ${describeJob(b)} · ${a.id} vs ${b.id}`,
    (body) => compareView(a, b, body),
  );
}
