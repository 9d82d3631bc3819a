// End-to-end check of the dashboard in Debian's headless chromium, driven by
// tests/dashboard.rs: upload the demo model, submit a vectormap job, watch the
// progress bar reach done, see the maps drawn (canvas pixels not blank), switch
// muscle and alpha, pick a direction and see its exact bound curves plotted,
// submit the optimum form (a server validation message shown next to its field,
// then a valid one) and the polytope form (its figure loaded through a blob:
// URL), and the token flow: a 401 raises the token prompt, and the stored token
// is sent as a bearer header on every request, figures included. Fails on any
// console error (except the 4xx the test provokes itself). Saves a screenshot.
//
// A fresh profile (--user-data-dir) per run, removed afterwards.
// usage: node dashboard.mjs BASE_URL MODEL_FILE SCREENSHOT_PNG
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const [base, modelFile, screenshot] = process.argv.slice(2);
const profile = mkdtempSync(join(tmpdir(), 'musclefeas-chromium-'));
const browser = await chromium.launchPersistentContext(profile, {
  headless: true,
  viewport: { width: 1400, height: 1100 },
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  timeout: 20000,
});
const errors = [];
const step = (s) => console.log(`[dashboard] ${s}`);
try {
  const page = browser.pages()[0] || (await browser.newPage());
  page.setDefaultTimeout(20000);
  // The browser logs each 4xx answer as a console error; only the statuses a
  // step provokes on purpose are let through, while that step runs.
  let expectedStatus = [];
  page.on('console', (m) => {
    if (m.type() !== 'error') return;
    const status = /the server responded with a status of (\d+)/.exec(m.text());
    if (status && expectedStatus.includes(+status[1])) return;
    errors.push(`console: ${m.text()}`);
  });
  page.on('pageerror', (e) => errors.push(`page: ${e.message}`));
  page.on('requestfailed', (r) => errors.push(`request failed: ${r.url()}`));
  // Nothing may leave loopback.
  await page.route('**/*', (route) => (route.request().url().startsWith(base) || route.request().url().startsWith('data:')
    ? route.continue() : (errors.push(`external request: ${route.request().url()}`), route.abort())));

  /** Submits the job form; returns the new job's id (from the status line). */
  const submit = async () => {
    const before = await page.textContent('#message');
    await page.click('#job-submit');
    await page.waitForFunction((prev) => {
      const t = document.getElementById('message').textContent;
      return t !== prev && t.startsWith('submitted j_');
    }, before);
    return (await page.textContent('#message')).split(' ').pop();
  };

  await page.goto(base + '/');
  await page.waitForSelector('#message:text("ready")');
  step('loaded');
  await page.setInputFiles('#input-file', modelFile);
  await page.waitForSelector('#moment-arms td');
  step('model uploaded and inspected');

  await page.selectOption('#job-kind', 'vectormap');
  await page.fill('input[name=dir_count]', '300');
  await page.fill('input[name=alphas]', '0.5,0.9,1.0');
  const id = await submit();
  const row = page.locator(`#job-table tbody tr[data-job="${id}"]`);
  await row.locator('.status-succeeded').waitFor();
  const [done, max] = await row.locator('progress').evaluate((p) => [p.value, p.max]);
  if (!(max > 0 && done === max)) throw new Error(`progress ${done}/${max} at success`);
  step(`job succeeded, progress ${done}/${max}`);

  await row.locator('button:text("view")').click();
  await page.waitForFunction(() => +(document.body.dataset.renders || 0) >= 1);
  // Distinct colours in a canvas (via a 2-D copy, which works for WebGL too).
  const colours = (id) => page.evaluate((id) => {
    const src = document.getElementById(id);
    if (!src) return -1;
    const c = document.createElement('canvas');
    c.width = src.width; c.height = src.height;
    const ctx = c.getContext('2d');
    ctx.drawImage(src, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    const seen = new Set();
    for (let i = 0; i < d.length; i += 16) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    return seen.size;
  }, id);
  for (const id of ['map2d', 'lower', 'upper', 'globe']) {
    const n = await colours(id);
    if (n === -1 && id === 'globe') { step('no WebGL here: globe replaced by a note'); continue; }
    if (n < 5) throw new Error(`canvas #${id} looks blank (${n} colours)`);
    step(`#${id}: ${n} colours`);
  }
  const snapshot = () => page.evaluate(() => document.getElementById('upper').toDataURL());
  const before = await snapshot();
  let renders = await page.evaluate(() => +document.body.dataset.renders);
  await page.selectOption('#muscle', { index: 1 });
  await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
  const afterMuscle = await snapshot();
  renders = await page.evaluate(() => +document.body.dataset.renders);
  await page.locator('#alpha').fill('0');
  await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
  const label = await page.textContent('#alpha-label');
  if (label !== '0.5') throw new Error(`alpha label ${label}`);
  const afterAlpha = await snapshot();
  if (before === afterMuscle || afterMuscle === afterAlpha) throw new Error('bound maps did not change with muscle and alpha');
  step('muscle and alpha switched, maps redrawn');

  // Drag the globe: it must redraw differently.
  const globe = page.locator('#globe');
  if (await globe.count()) {
    const g0 = await page.evaluate(() => document.getElementById('globe').toDataURL());
    const b = await globe.boundingBox();
    await page.mouse.move(b.x + b.width / 2, b.y + b.height / 2);
    await page.mouse.down();
    await page.mouse.move(b.x + b.width / 2 + 60, b.y + b.height / 2 + 20, { steps: 5 });
    await page.mouse.up();
    const g1 = await page.evaluate(() => document.getElementById('globe').toDataURL());
    if (g0 === g1) throw new Error('globe did not rotate on drag');
    step('globe rotates');
  }
  // Pick a direction on the 2-D map: a one-direction exact job, then its curves.
  const curves = () => page.evaluate(() => +(document.body.dataset.curves || 0));
  await page.locator('#map2d').click({ position: { x: 130, y: 130 } });
  await page.waitForFunction(() => +(document.body.dataset.curves || 0) >= 1, null, { timeout: 30000 });
  const plot = async () => page.evaluate(() => {
    const svg = document.querySelector('#curves-plot svg');
    const n = (sel) => (svg.querySelector(sel)?.getAttribute('points') || '').trim().split(/\s+/).filter(Boolean).length;
    return { lower: n('polyline.lower'), upper: n('polyline.upper'), band: n('polygon.band'), title: svg.querySelector('title').textContent };
  });
  let p = await plot();
  if (p.lower < 2 || p.upper < 2 || p.band < 4) throw new Error(`exact curves not drawn: ${JSON.stringify(p)}`);
  const muscleNow = await page.inputValue('#muscle');
  if (!p.title.startsWith(`${muscleNow}:`)) throw new Error(`curves title ${p.title} is not for ${muscleNow}`);
  // The plot has exactly the breakpoints the service returns for that job.
  const served = await page.evaluate(async (m) => {
    const el = document.getElementById('curves-plot');
    const r = await (await fetch(`/v1/jobs/${el.dataset.job}/result?muscles=${m}`)).json();
    const b = r.bounds[m];
    return { lower: b.lower_curve[+el.dataset.direction].length, upper: b.upper_curve[+el.dataset.direction].length };
  }, muscleNow);
  if (served.lower !== p.lower || served.upper !== p.upper) throw new Error(`plotted ${JSON.stringify(p)}, served ${JSON.stringify(served)}`);
  const status = await page.textContent('#curves-status');
  if (!/^job j_\w+ done$/.test(status)) throw new Error(`curves status: ${status}`);
  step(`exact curves of ${muscleNow}: ${p.lower} lower and ${p.upper} upper breakpoints (${status})`);
  let c0 = await curves();
  await page.selectOption('#muscle', { index: 0 });
  await page.waitForFunction((n) => +document.body.dataset.curves > n, c0);
  p = await plot();
  if (!p.title.startsWith(`${await page.inputValue('#muscle')}:`)) throw new Error(`curves not redrawn for the new muscle: ${p.title}`);
  step('curves follow the muscle selector');
  await page.screenshot({ path: screenshot, fullPage: true });
  step(`screenshot ${screenshot}`);

  // The optimum form: the server's validation message next to its field, then a valid job.
  const submitAndView = async (kind) => {
    const id = await submit();
    const r = page.locator(`#job-table tbody tr[data-job="${id}"]`);
    await r.locator('.status-succeeded').waitFor();
    const renders = await page.evaluate(() => +document.body.dataset.renders);
    await r.locator('button:text("view")').click();
    await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
    step(`${kind} job ${id} succeeded and is shown`);
    return id;
  };
  await page.selectOption('#job-kind', 'optimum');
  await page.fill('input[name=alpha]', '1.5');
  expectedStatus = [422];
  await page.click('#job-submit');
  const msg = page.locator('label[data-path="/alpha"] .field-error');
  await page.waitForFunction(() => document.querySelector('label[data-path="/alpha"] .field-error').textContent !== '');
  expectedStatus = [];
  const text = await msg.textContent();
  if (!/\[0, 1\]/.test(text)) throw new Error(`alpha message: ${text}`);
  step(`optimum form shows the server's message: ${text}`);
  await page.fill('input[name=alpha]', '0.9');
  await submitAndView('optimum');
  if ((await page.locator('#optimum-table tr').count()) !== 9) throw new Error('optimum table is not one row per muscle');
  if (await page.textContent('label[data-path="/alpha"] .field-error')) throw new Error('stale field error after a valid submission');

  // The polytope form: its figure comes through a blob: URL.
  await page.selectOption('#job-kind', 'polytope');
  const polytope = await submitAndView('polytope');
  const figure = async () => page.evaluate(() => {
    const img = document.querySelector('img[data-figure=polytope]');
    return img && img.complete ? { w: img.naturalWidth, src: img.src.slice(0, 5) } : null;
  });
  let f = await figure();
  if (!f || f.w < 100 || f.src !== 'blob:') throw new Error(`polytope figure not shown: ${JSON.stringify(f)}`);
  step('polytope figure shown from a blob: URL');

  // Tokens: a server that wants one (simulated here: 401 without it, the
  // header stripped before the request reaches the anonymous test server).
  const seen = [];
  await page.route(`${base}/**`, (route) => {
    const req = route.request();
    const path = new URL(req.url()).pathname;
    if (!path.startsWith('/v1/') && path !== '/openapi.json') return route.continue();
    const auth = req.headers().authorization;
    seen.push([path, auth]);
    if (auth !== 'Bearer lab-token') {
      return route.fulfill({ status: 401, headers: { 'content-type': 'application/problem+json', 'www-authenticate': 'Bearer realm="musclefeas"' },
        body: JSON.stringify({ type: '/problems/unauthorized', title: 'Unauthorized', status: 401, detail: 'a bearer token is required' }) });
    }
    const headers = { ...req.headers() };
    delete headers.authorization;
    return route.continue({ headers });
  });
  expectedStatus = [401];
  await page.reload();
  await page.waitForSelector('#auth-prompt:visible');
  const prompt = await page.textContent('#auth-prompt');
  if (!prompt.startsWith('Token needed')) throw new Error(`auth prompt: ${prompt}`);
  step(`401 prompts: ${prompt}`);
  expectedStatus = [];
  await page.fill('#token', 'lab-token');
  await page.click('#token-form button');
  await page.waitForSelector('#message:text("ready")');
  if (await page.isVisible('#auth-prompt')) throw new Error('auth prompt still shown with a good token');
  if (await page.evaluate(() => localStorage.getItem('musclefeas.token')) !== 'lab-token') throw new Error('token not stored');
  const from = seen.length;
  await page.locator(`#job-table tbody tr[data-job="${polytope}"] button:text("view")`).click();
  await page.waitForFunction(() => {
    const img = document.querySelector('img[data-figure=polytope]');
    return img && img.complete && img.naturalWidth > 0;
  });
  const after = seen.slice(from);
  if (!after.some(([path]) => path.includes('/figures/'))) throw new Error('figure not fetched through fetch()');
  const bare = after.filter(([, auth]) => auth !== 'Bearer lab-token');
  if (bare.length) throw new Error(`requests without the token: ${JSON.stringify(bare)}`);
  step(`token sent on ${after.length} requests, figure included`);
  await page.unroute(`${base}/**`);
} catch (e) {
  errors.push(`failed: ${e.message}`);
} finally {
  await browser.close();
  rmSync(profile, { recursive: true, force: true });
}
if (errors.length) {
  console.error(errors.join('\n'));
  process.exit(1);
}
console.log('[dashboard] ok');
