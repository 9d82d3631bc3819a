// The job forms of the motion kinds (a model, a motion and, for
// motion_feasibility, a task uploaded with POST /v1/tasks) and what tells
// their jobs apart in the job list.

import { defaultOf } from "./kinds.js";
import {
  clean,
  directions,
  frames,
  json,
  limits,
  list,
  model,
  motion,
  number,
  raw,
  readDirections,
  readFrames,
  select,
  solver,
  task,
  text,
} from "./form.js";

const muscles = (ph) => text("muscles", "/muscles", "Muscles (blank: all)", "", 18, ph);
const readMuscles = (f) => (raw(f, "muscles") ? list(raw(f, "muscles")) : undefined);

export const MOTION_KINDS = {
  motion_feasibility: {
    fields: () =>
      model() +
      motion() +
      task() +
      frames() +
      muscles("flexor,extensor") +
      limits() +
      solver("motion_feasibility"),
    read: (f) =>
      clean({
        model: f.model.value,
        motion: f.motion.value,
        task: f.task.value,
        frames: readFrames(f),
        muscles: readMuscles(f),
        activation_limits: json(f, "limits", "/activation_limits"),
        solver: f.solver.value,
      }),
  },
  motion_vectormap: {
    fields: () =>
      model() +
      motion() +
      directions(500) +
      frames() +
      text("muscles", "/muscles", "Muscles with bounds (blank: none)", "", 18, "flexor") +
      text(
        "alphas",
        "/alphas",
        "Alphas of the bounds",
        defaultOf("motion_vectormap", "/alphas"),
        22,
      ) +
      select("volume", "/volume", "Polytope volume per frame", ["no", "yes"], "no") +
      limits() +
      solver("motion_vectormap"),
    read: (f) =>
      clean({
        model: f.model.value,
        motion: f.motion.value,
        directions: readDirections(f),
        frames: readFrames(f),
        muscles: readMuscles(f),
        alphas:
          raw(f, "muscles") && raw(f, "alphas") ? list(raw(f, "alphas")).map(number) : undefined,
        volume: f.volume.value === "yes" || undefined,
        activation_limits: json(f, "limits", "/activation_limits"),
        solver: f.solver.value,
      }),
  },
};

/** What tells jobs of the motion kinds apart (`nameOf`: an input's name). */
export function motionParameters(p, { nameOf, dirs, limits: lim }) {
  const fr = p.frames
    ? [
        p.frames.from != null || p.frames.to != null
          ? `${p.frames.from ?? ""}–${p.frames.to ?? ""} s`
          : "",
        p.frames.every > 1 ? `every ${p.frames.every}th frame` : "",
      ]
    : [];
  return {
    motion_feasibility: () => [
      nameOf(p.motion),
      `task ${nameOf(p.task)}`,
      ...fr,
      p.muscles ? `${p.muscles.length} muscles` : "",
      lim,
    ],
    motion_vectormap: () => [
      nameOf(p.motion),
      dirs(p.directions),
      ...fr,
      p.muscles && p.muscles.length ? `bounds of ${p.muscles.length} muscles` : "",
      p.volume ? "volume" : "",
      lim,
    ],
  };
}
