// What the browser tests of the kneesim UI share: the command line, the checks and their summary
// line, `kneesim serve` on a free port (with its request log), the steps on the page (written
// against a small driver interface, so that one flow runs in Chromium through playwright-core and
// in Firefox through puppeteer-core), and the clean SIGTERM stop. The packages come from
// assets/web/node_modules (.ci/install-web.sh).
import { spawn } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..', '..');
// require() of the UI's npm packages (assets/web/node_modules).
export const requireWeb = createRequire(path.join(root, 'assets', 'web', 'package.json'));

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

export function arg(name, fallback) {
  const i = process.argv.indexOf(name);
  return i > 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}

// Each check prints one line; finish() prints "N passed, M failed" and exits 1 on any failure.
export class Checks {
  constructor() { this.results = []; }
  check(name, ok, detail = '') {
    this.results.push({ name, ok: !!ok });
    console.log(`${ok ? 'ok  ' : 'FAIL'} ${name}${detail ? ` (${detail})` : ''}`);
  }
  finish() {
    const failed = this.results.filter((r) => !r.ok).length;
    console.log(`${this.results.length - failed} passed, ${failed} failed`);
    process.exit(failed ? 1 : 0);
  }
}

// Starts `kneesim serve` on a free port with a fresh job database and the request log in a file;
// url resolves with the URL it prints.
function startServer({ exe, engine, ui, accessLog }) {
  const db = path.join(mkdtempSync(path.join(os.tmpdir(), 'kneesim-ui-db-')), 'jobs.db');
  const args = ['serve', '--port', '0', '--db', db, '--access-log', accessLog];
  if (engine) args.push('--engine', engine);
  if (ui) args.push('--ui', ui);
  const proc = spawn(exe, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  let stderr = '';
  proc.stderr.on('data', (d) => { stderr += d.toString(); });
  const url = new Promise((resolve, reject) => {
    let out = '';
    const timer = setTimeout(() => reject(new Error(`no URL from kneesim serve within 120 s; stderr: ${stderr.slice(-2000)}`)), 120000);
    proc.stdout.on('data', (d) => {
      out += d.toString();
      const m = out.match(/serving (http:\/\/[^\s]+)/);
      if (m) { clearTimeout(timer); resolve(m[1]); }
    });
    proc.on('exit', (code) => { clearTimeout(timer); reject(new Error(`kneesim serve exited with ${code}: ${stderr.slice(-2000)}`)); });
  });
  return { proc, url, stderr: () => stderr, db };
}

// The request log's lines: time remote method target status bytes duration_ms.
function readAccessLog(file) {
  if (!existsSync(file)) return [];
  return readFileSync(file, 'utf8').split('\n').filter(Boolean).map((line) => {
    const f = line.split(' ');
    return { line, method: f[2], target: f[3], status: Number(f[4]), durationMs: Number(f[6]) };
  });
}

// The steps on the page. The driver d (see playwrightDriver, puppeteerDriver) has:
//   goto(url), evaluate(fn, arg), waitFor(fn, arg, timeoutMs), click(sel), fill(sel, text),
//   setChecked(sel, on), select(sel, value), dispatch(sel, eventType), count(sel), innerText(sel),
//   waitVisible(sel, visible, timeoutMs), elementShot(sel) (a PNG Buffer of what the element
//   shows), screenshot(file) (the whole page), and errors: console errors and
//   uncaught exceptions of the page, collected as they come.
async function pageChecks(d, url, { check, screenshot }) {
  await d.goto(url);

  // First run on load.
  await d.waitFor(() => window.kneesim && window.kneesim.runCount >= 1, null, 60000);
  check('page loads and runs the defaults', true);
  check('uPlot is served from the build (no CDN)', await d.evaluate(() => typeof uPlot === 'function'));
  const params = await d.evaluate(() => window.kneesim.params.map((p) => p.name));
  check('parameter panel built from /api/parameters',
    params.includes('prosthesis.mass_kg') && (await d.count('#p-prosthesis-mass_kg')) === 1, params.length + ' parameters');

  const snapshot = () => d.evaluate(() => ({
    runId: window.kneesim.run.run_id,
    summary: document.querySelector('#summary').innerText,
    knee: document.querySelector('#plot-knee canvas').toDataURL(),
    torque: document.querySelector('#plot-torque canvas').toDataURL(),
    clearance: document.querySelector('#plot-clearance canvas').toDataURL(),
    mass: window.kneesim.run.request.prosthesis.mass_kg,
  }));
  const before = await snapshot();
  check('summary shown', before.summary.includes('clearance'), before.summary.split('\n')[0]);

  // Change the prosthesis mass, then run (run-on-change off, so that one run follows the change).
  await d.setChecked('#autorun', false);
  await d.fill('#p-prosthesis-mass_kg', '2.5');
  await d.dispatch('#p-prosthesis-mass_kg', 'change');
  await d.click('#run');
  await d.waitFor((id) => window.kneesim.run && window.kneesim.run.run_id !== id && !window.kneesim.busy
    && window.kneesim.run.request.prosthesis.mass_kg === 2.5, before.runId, 60000);
  await sleep(300);  // let uPlot paint
  const after = await snapshot();
  check('the run used the new mass', after.mass === 2.5, `${before.mass} -> ${after.mass} kg`);
  check('summary changed', after.summary !== before.summary);
  check('summary marks changed rows', (await d.count('#summary tr.changed')) > 0);
  check('knee angle plot changed', after.knee !== before.knee);
  check('torque plot changed', after.torque !== before.torque);
  check('clearance plot changed', after.clearance !== before.clearance);

  // The stream: frames arrive and change (the <img> shows the MJPEG stream). What the page shows
  // is compared, not a canvas copy: Firefox's drawImage of a multipart image keeps giving one frame.
  await d.waitFor(() => document.querySelector('#stream').naturalWidth > 0, null, 20000);
  const f1 = await d.elementShot('#stream');
  await sleep(700);
  const f2 = await d.elementShot('#stream');
  const w = await d.evaluate(() => document.querySelector('#stream').naturalWidth);
  check('stream frames arrive', w === 640, `${w} px wide`);
  check('stream frames change (the swing plays)', f1.length > 0 && !f1.equals(f2));
  const health = await d.evaluate(async () => (await fetch('/api/health')).json());
  check('server counts the open stream', health.streams >= 1, `${health.streams} open`);
  // Pause shows a still frame.
  await d.click('#play');
  await d.waitFor(() => document.querySelector('#stream').src.includes('frame.jpg'), null, 5000);
  check('pause switches to a still frame', true);
  await d.click('#play');

  // What-if sweep of the prosthesis mass.
  await d.select('#sweep-param', 'prosthesis.mass_kg');
  await d.fill('#sweep-steps', '5');
  await d.click('#sweep-run');
  await d.waitFor(() => window.kneesim.sweepCount >= 1, null, 120000);
  const sweep = await d.evaluate(() => window.kneesim.sweep);
  check('sweep returns one summary per value', sweep.results.length === 5 && sweep.results.every((r) => r.summary),
    sweep.values.join(', ') + ' kg');
  check('sweep plots drawn', (await d.count('.sweep-plots canvas')) >= 4);

  // A batch job submitted from the page: its progress bar fills as the runs finish.
  await d.fill('#job-spec', '{"name": "ui test", "base": {"cadence_spm": 100}, "grid": {"gains.kp": [20, 30, 40, 50]}}');
  await d.click('#job-submit');
  await d.waitFor(() => {
    const k = window.kneesim;
    const j = k.lastJob !== null && k.jobs.find((x) => x.job_id === k.lastJob);
    return j && j.status === 'done';
  }, null, 120000);
  const bar = await d.evaluate(() => {
    const row = document.querySelector(`#jobs tr[data-job="${window.kneesim.lastJob}"] progress`);
    return row ? { value: row.value, max: row.max } : null;
  });
  check('job progress bar full when done', bar && bar.max === 4 && bar.value === 4, JSON.stringify(bar));

  // A bad value shows the API's message next to the form (the 400 it causes is expected).
  const errorsBefore = d.errors.length;
  await d.fill('#p-gains-kp', '-5');
  await d.dispatch('#p-gains-kp', 'change');
  await d.click('#run');
  await d.waitVisible('#error', true, 10000);
  const errText = await d.innerText('#error');
  check('a bad value shows the error with the allowed range', /gains\.kp/.test(errText) && /range/.test(errText), errText);
  d.errors.splice(errorsBefore);
  await d.fill('#p-gains-kp', '25');
  await d.dispatch('#p-gains-kp', 'change');
  await d.click('#run');
  await d.waitVisible('#error', false, 10000);
  await sleep(800);

  await d.screenshot(screenshot);
  console.log(`screenshot: ${screenshot}`);
  check('no errors in the page', d.errors.length === 0, d.errors.join(' | '));
}

// The whole test: server, browser (launch() resolves with {driver, close}), page steps, the
// server's request log, SIGTERM.
export async function runBrowserTest({ name, usage, launch }) {
  const checks = new Checks();
  const check = checks.check.bind(checks);
  const exe = arg('--exe');
  const outDir = path.resolve(arg('--out', path.join(os.tmpdir(), 'kneesim-browser-test')));
  const engine = arg('--engine', null);
  const ui = arg('--ui', null);  // another UI folder (default: the build's)
  if (!exe) {
    console.error(`usage: ${usage}`);
    process.exit(2);
  }
  const t0 = Date.now();
  let server = null;
  const accessLog = path.join(outDir, `access-${name}.log`);
  try {
    mkdirSync(outDir, { recursive: true });
    rmSync(accessLog, { force: true });
    server = startServer({ exe, engine, ui, accessLog });
    const url = await server.url;
    console.log(`server at ${url}`);
    const browser = await launch();
    console.log(`browser: ${browser.version}`);
    try {
      await pageChecks(browser.driver, url, { check, screenshot: path.join(outDir, `${name}.png`) });
    } catch (e) {
      const errors = browser.driver.errors;
      if (errors.length) console.log(`errors in the page so far: ${errors.join(' | ')}`);
      throw e;
    } finally {
      await browser.close();
    }

    // SIGTERM: the server stops cleanly.
    const exited = new Promise((resolve) => server.proc.once('exit', (code, sig) => resolve({ code, sig })));
    server.proc.kill('SIGTERM');
    const ex = await Promise.race([exited, sleep(10000).then(() => null)]);
    check('kneesim serve stops on SIGTERM with exit code 0', ex && ex.code === 0, ex ? `code ${ex.code}` : 'still running');
    if (!ex) server.proc.kill('SIGKILL');
    server.proc = null;

    // Every request the page made was answered without an error, but for the deliberately bad run.
    const log = readAccessLog(accessLog);
    const bad = log.filter((l) => !(l.status < 400) && !(l.status === 400 && l.method === 'POST' && l.target === '/api/simulate'));
    check('request log: every request of the page answered without error', log.length > 0 && bad.length === 0,
      `${log.length} requests${bad.length ? '; ' + bad.map((l) => l.line).join(' | ') : ''}`);
    check('request log: the stream was served', log.some((l) => /\/stream\.mjpeg/.test(l.target) && l.status === 200));
  } catch (e) {
    check(`${name} test ran to the end`, false, e.stack || String(e));
  } finally {
    if (server && server.proc) server.proc.kill('SIGKILL');
    if (server) rmSync(path.dirname(server.db), { recursive: true, force: true });
    console.log(`${name}: ${((Date.now() - t0) / 1000).toFixed(1)} s`);
    checks.finish();
  }
}

// Collects the page's console errors and uncaught exceptions into an array.
function collectErrors(page) {
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  return errors;
}

// The driver interface over a playwright-core page.
export function playwrightDriver(page) {
  return {
    errors: collectErrors(page),
    goto: (url) => page.goto(url, { waitUntil: 'domcontentloaded' }),
    evaluate: (fn, a) => page.evaluate(fn, a),
    waitFor: (fn, a, timeout) => page.waitForFunction(fn, a, { timeout }),
    click: (sel) => page.click(sel),
    fill: (sel, text) => page.fill(sel, text),
    setChecked: (sel, on) => (on ? page.check(sel) : page.uncheck(sel)),
    select: (sel, value) => page.selectOption(sel, value),
    dispatch: (sel, type) => page.dispatchEvent(sel, type),
    count: (sel) => page.locator(sel).count(),
    innerText: (sel) => page.locator(sel).innerText(),
    waitVisible: (sel, visible, timeout) => page.waitForSelector(sel, { state: visible ? 'visible' : 'hidden', timeout }),
    elementShot: (sel) => page.locator(sel).screenshot(),
    screenshot: (file) => page.screenshot({ path: file, fullPage: true }),
  };
}

// The driver interface over a puppeteer-core page (Firefox through WebDriver BiDi).
export function puppeteerDriver(page) {
  return {
    errors: collectErrors(page),
    goto: (url) => page.goto(url, { waitUntil: 'domcontentloaded' }),
    evaluate: (fn, a) => page.evaluate(fn, a),
    waitFor: (fn, a, timeout) => page.waitForFunction(fn, { timeout, polling: 100 }, a),
    click: (sel) => page.click(sel),
    fill: (sel, text) => page.locator(sel).fill(text),
    setChecked: async (sel, on) => {
      if ((await page.$eval(sel, (e) => e.checked)) !== on) await page.click(sel);
    },
    select: (sel, value) => page.select(sel, value),
    dispatch: (sel, type) => page.$eval(sel, (e, t) => e.dispatchEvent(new Event(t, { bubbles: true })), type),
    count: (sel) => page.$$eval(sel, (els) => els.length),
    innerText: (sel) => page.$eval(sel, (e) => e.innerText),
    waitVisible: (sel, visible, timeout) => page.waitForSelector(sel, visible ? { visible: true, timeout } : { hidden: true, timeout }),
    elementShot: async (sel) => Buffer.from(await (await page.$(sel)).screenshot()),
    screenshot: (file) => page.screenshot({ path: file, fullPage: true }),
  };
}
