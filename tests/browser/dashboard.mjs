// End-to-end check of the dashboard in Debian's headless chromium, driven by
// tests/dashboard.rs: upload the demo model, submit a vectormap job, watch the
// progress bar reach done, see the maps drawn (canvas pixels not blank), switch
// muscle and alpha, and fail on any console error. Saves a screenshot.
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
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`page: ${e.message}`));
  page.on('requestfailed', (r) => errors.push(`request failed: ${r.url()}`));
  // Nothing may leave loopback.
  await page.route('**/*', (route) => (route.request().url().startsWith(base) || route.request().url().startsWith('data:')
    ? route.continue() : (errors.push(`external request: ${route.request().url()}`), route.abort())));

  await page.goto(base + '/');
  await page.waitForSelector('#message:text("ready")');
  step('loaded');
  await page.setInputFiles('#input-file', modelFile);
  await page.waitForSelector('#moment-arms td');
  step('model uploaded and inspected');

  await page.selectOption('#job-kind', 'vectormap');
  await page.fill('input[name=fibonacci]', '300');
  await page.fill('input[name=alphas]', '0.5,0.9,1.0');
  await page.click('#job-submit');
  const row = page.locator('#job-table tbody tr').first();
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
  await page.screenshot({ path: screenshot, fullPage: true });
  step(`screenshot ${screenshot}`);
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
