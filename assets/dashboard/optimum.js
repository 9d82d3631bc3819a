// The optimum view: the min-sum-of-squares activation of each muscle inside
// its feasible range at one direction and alpha.

import { api, esc } from "./api.js";
import { caption, downloads, rendered, resultPath, tableLinks } from "./panel.js";

export async function optimumView(job, body) {
  const r = await api(resultPath(job.id));
  body.innerHTML = `<p class="caption">${esc(caption(job, 1, "direction"))}</p>
    <p>Force ${Number(r.force).toFixed(1)} N of
    ${Number(r.max_force).toFixed(1)} N; sum of squares ${Number(r.sum_squares).toFixed(4)}. Bars: the feasible activation range; dot: the optimum.</p>
    <div class="table-box" tabindex="0"><table id="optimum-table" class="optimum"><tr><th scope="col">muscle</th><th scope="col">activation range and optimum</th><th scope="col">lower</th><th scope="col">optimum</th><th scope="col">upper</th></tr>
    ${r.muscles
      .map(
        (
          m,
          i,
        ) => `<tr><th scope="row">${esc(m)}</th><td><div class="range" role="img" aria-label="${esc(m)}: feasible ${r.lower[i].toFixed(3)} to ${r.upper[i].toFixed(3)}, optimum ${r.activation[i].toFixed(3)}"><div class="feasible" style="left:${100 * r.lower[i]}%;width:${100 * Math.max(0, r.upper[i] - r.lower[i])}%"></div>
      <div class="dot" style="left:${100 * r.activation[i]}%"></div></div></td>
      <td class="mono">${r.lower[i].toFixed(3)}</td><td class="mono">${r.activation[i].toFixed(3)}</td><td class="mono">${r.upper[i].toFixed(3)}</td></tr>`,
      )
      .join("")}</table></div>
    <p class="downloads" id="downloads"></p>`;
  downloads("downloads", [
    ["table CSV", optimumCsv(r, caption(job, 1, "direction")), `optimum-${job.id}.csv`],
    // The server's table: a column per muscle; rows lower, optimum, upper, position.
    ...tableLinks(job, "by muscle "),
    ["JSON", resultPath(job.id), `${job.id}.json`],
  ]);
  rendered();
}

/** The table shown as CSV: per muscle its feasible range and the optimum, under
 *  a comment line with the caption, direction, alpha and forces. */
function optimumCsv(r, cap) {
  return () => {
    const head = `# ${cap} · direction (${r.direction.join(", ")}) · α = ${r.alpha} · force ${r.force} N of ${r.max_force} N`;
    const rows = r.muscles.map((m, i) => `${m},${r.lower[i]},${r.activation[i]},${r.upper[i]}`);
    return new Blob([`${head}\nmuscle,lower,optimum,upper\n${rows.join("\n")}\n`], {
      type: "text/csv",
    });
  };
}
