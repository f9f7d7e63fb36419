// kneesim browser UI: parameter panel from /api/parameters, runs by POST /api/simulate, the rendered
// swing as an MJPEG stream, uPlot charts of the run and of what-if sweeps. No build step.
'use strict';

const $ = (sel) => document.querySelector(sel);
const state = {
  params: [], sweepable: [], summaryKeys: [], trials: [], values: {},
  run: null, prevSummary: null, runCount: 0, busy: false, queued: false,
  playing: true, speed: 0.5, streamStart: 0, streamT0: 0,
  plots: {}, sweep: null, sweepCount: 0,
  jobs: [], lastJob: null, jobsTimer: null,
};
window.kneesim = state;  // for the browser test and the curious

// ---- API ------------------------------------------------------------------------------------
async function api(method, path, body) {
  const opts = { method, headers: {} };
  if (body !== undefined) {
    opts.headers['Content-Type'] = 'application/json';
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  let j = null;
  try { j = await r.json(); } catch (e) { /* not JSON */ }
  if (!r.ok) {
    const err = new Error((j && j.error && j.error.message) || `${r.status} ${r.statusText}`);
    err.api = j && j.error;
    throw err;
  }
  return j;
}

// ---- parameter panel ----------------------------------------------------------------------
const GROUP_TITLES = { walking: 'walking', controller: 'controller', prosthesis: 'prosthesis (link 3)', gains: 'gains', fit: 'fit of the maps' };

function fmt(v, digits = 4) {
  if (v === null || v === undefined) return '—';
  if (typeof v === 'boolean') return v ? 'yes' : 'no';
  if (typeof v !== 'number') return String(v);
  if (v !== 0 && (Math.abs(v) < 1e-3 || Math.abs(v) >= 1e5)) return v.toExponential(3);
  return Number(v.toPrecision(digits)).toString();
}

function paramId(name) { return 'p-' + name.replace(/\./g, '-'); }

function buildPanel() {
  const root = $('#param-groups');
  root.innerHTML = '';
  const groups = {};
  for (const p of state.params) (groups[p.group] = groups[p.group] || []).push(p);
  for (const [g, list] of Object.entries(groups)) {
    const fs = document.createElement('fieldset');
    fs.innerHTML = `<legend>${GROUP_TITLES[g] || g}</legend>`;
    for (const p of list) fs.appendChild(buildParam(p));
    root.appendChild(fs);
  }
  refreshTrialChoices();
}

// One control per parameter of GET /api/parameters (physics' parameter table): its label, symbol
// and unit as the table gives them; a parameter whose default is a rule shows "auto".
function buildParam(p) {
  const div = document.createElement('div');
  div.className = 'param';
  div.dataset.name = p.name;
  div.title = p.description + (p.default_rule ? ` (auto: ${p.default_rule})` : '');
  const id = paramId(p.name);
  const unit = p.unit ? `<span class="unit">${p.unit}</span>` : '';
  const symbol = p.symbol ? ` <span class="symbol">${p.symbol}</span>` : '';
  div.innerHTML = `<label class="name" for="${id}"><span>${p.label || p.name}</span>${symbol}${unit}</label>`;
  const row = document.createElement('div');
  row.className = 'row';
  if (p.type === 'number' || p.type === 'integer') {
    const range = document.createElement('input');
    range.type = 'range';
    range.min = p.slider_min ?? p.min; range.max = p.slider_max ?? p.max; range.step = p.step || 'any';
    range.value = p.default ?? p.typical;
    range.setAttribute('aria-label', p.name);
    const num = document.createElement('input');
    num.type = 'number'; num.id = id; num.min = p.min; num.max = p.max; num.step = 'any';
    num.value = p.default ?? '';
    if (p.nullable) num.placeholder = 'auto';
    range.addEventListener('input', () => { num.value = range.value; onChange(p.name, Number(range.value)); });
    num.addEventListener('change', () => {
      if (num.value !== '') range.value = num.value;
      onChange(p.name, num.value === '' ? null : Number(num.value));
    });
    row.append(range, num);
    div.appendChild(row);
    const rng = document.createElement('div');
    rng.className = 'range';
    rng.textContent = `${p.allowed}${p.nullable ? ' · empty: auto' : ''} · ${p.description}`;
    div.appendChild(rng);
  } else if (p.type === 'choice' || p.name === 'trial') {
    const sel = document.createElement('select');
    sel.id = id;
    if (p.nullable && p.name !== 'trial') sel.add(new Option('auto', ''));
    for (const c of p.choices || []) sel.add(new Option(p.descriptions && p.descriptions[c] ? `${c} — ${p.descriptions[c]}` : c, c));
    sel.value = p.default ?? '';
    sel.addEventListener('change', () => {
      onChange(p.name, sel.value === '' ? null : sel.value);
      if (p.name === 'subject' || p.name === 'condition') refreshTrialChoices();
    });
    row.appendChild(sel);
    div.appendChild(row);
  } else if (p.type === 'boolean') {
    const box = document.createElement('input');
    box.type = 'checkbox'; box.id = id; box.checked = Boolean(p.default);
    box.addEventListener('change', () => onChange(p.name, box.checked));
    row.appendChild(box);
    div.appendChild(row);
  } else {
    const inp = document.createElement('input');
    inp.type = 'text'; inp.id = id;
    inp.value = Array.isArray(p.default) ? p.default.join(', ') : (p.default ?? '');
    if (p.nullable) inp.placeholder = Array.isArray(p.typical) ? `auto (${p.typical.join(', ')})` : 'auto';
    inp.addEventListener('change', () => {
      const text = inp.value.trim();
      onChange(p.name, text === '' ? null : p.type === 'number_list' ? parseList(text) : text);
    });
    row.appendChild(inp);
    div.appendChild(row);
  }
  state.values[p.name] = p.default;
  return div;
}

function parseList(s) {
  const parts = s.split(/[\s,;]+/).filter(Boolean);
  return parts.map((x) => (isNaN(Number(x)) ? x : Number(x)));
}

// The trial picker lists the trials of the chosen subject and condition ("auto": by cadence).
function refreshTrialChoices() {
  const sel = document.getElementById(paramId('trial'));
  if (!sel) return;
  const keep = sel.value;
  sel.innerHTML = '';
  sel.add(new Option('auto (nearest cadence)', ''));
  const subject = state.values.subject, condition = state.values.condition;
  for (const t of state.trials) {
    if (t.source === 'upload' || ((!subject || t.subject === subject) && t.condition === condition))
      sel.add(new Option(`${t.id}${t.cadence_spm ? ` · ${fmt(t.cadence_spm, 3)} spm` : ''}`, t.id));
  }
  sel.value = [...sel.options].some((o) => o.value === keep) ? keep : '';
  state.values.trial = sel.value;
}

// The body of POST /api/simulate: the values set, dotted names nested. The cadence picks among
// steady trials only (initiation and termination trials are chosen by subject).
function requestBody() {
  const body = {};
  for (const [name, v] of Object.entries(state.values)) {
    if (v === null || v === undefined || v === '') continue;
    if (name === 'cadence_spm' && state.values.condition && state.values.condition !== 'steady') continue;
    const parts = name.split('.');
    if (parts.length === 2) (body[parts[0]] = body[parts[0]] || {})[parts[1]] = v;
    else body[name] = v;
  }
  return body;
}

let debounce = 0;
function onChange(name, value) {
  state.values[name] = value;
  if ($('#autorun').checked) {
    clearTimeout(debounce);
    debounce = setTimeout(runSimulation, 200);
  }
}

function showError(err) {
  const box = $('#error');
  document.querySelectorAll('.param.invalid').forEach((e) => e.classList.remove('invalid'));
  if (!err) { box.hidden = true; box.textContent = ''; return; }
  box.hidden = false;
  box.textContent = err.message;
  const field = err.api && err.api.field;
  if (field) {
    const el = document.querySelector(`.param[data-name="${field.replace(/\[\d+\]$/, '')}"]`);
    if (el) el.classList.add('invalid');
  }
}

// ---- runs ------------------------------------------------------------------------------------
async function runSimulation() {
  if (state.busy) { state.queued = true; return; }
  state.busy = true;
  $('#run').disabled = true;
  try {
    const t0 = performance.now();
    const run = await api('POST', '/api/simulate', requestBody());
    const ms = performance.now() - t0;
    state.prevSummary = state.run ? state.run.summary : null;
    state.run = run;
    state.runCount += 1;
    showError(null);
    $('#run-label').textContent = `${run.run_id} · ${run.trial_id} · ${run.controller} · ${ms.toFixed(0)} ms`;
    renderSummary(run);
    renderPlots(run);
    startStream(run.frames.t_begin_s);
    updateDownloads(run);
    refreshStatus();
  } catch (err) {
    showError(err);
  } finally {
    state.busy = false;
    $('#run').disabled = false;
    if (state.queued) { state.queued = false; runSimulation(); }
  }
}

const SUMMARY_LABELS = {
  min_heel_clearance_m: 'min heel clearance [m]', min_toe_clearance_m: 'min toe clearance, mid-swing [m]',
  min_foot_clearance_m: 'min foot clearance, mid-swing [m]', knee_angle_at_heel_contact_rad: 'knee at heel contact [rad]',
  locked_at_s: 'locked at [s]', peak_knee_torque_Nm: 'peak knee torque [N m]',
  knee_positive_work_J: 'knee positive work [J]', knee_negative_work_J: 'knee negative work [J]', knee_work_J: 'knee net work [J]',
  rms_error_vs_inertial_rad: 'RMS vs inertial motion [rad]', rms_error_vs_reference_rad: 'RMS vs recorded knee [rad]',
  heel_marker_rms_vs_recorded_m: 'heel marker RMS vs recorded [m]', floor_contact: 'floor contact before heel contact',
};
function fmtSummary(k, v, run) {
  if (k === 'floor_contact') return v ? `${v.point}, ${v.phase}-swing, ${fmt(v.before_heel_contact_s, 3)} s early` : 'none';
  if (k === 'locked_at_s' && typeof v === 'number') return fmt(v - run.events.toe_off_s, 3) + ' after toe-off';
  return fmt(v);
}
function renderSummary(run) {
  const tb = $('#summary tbody');
  tb.innerHTML = '';
  for (const [k, v] of Object.entries(run.summary)) {
    const tr = document.createElement('tr');
    tr.dataset.key = k;
    const prev = state.prevSummary ? state.prevSummary[k] : undefined;
    if (state.prevSummary && JSON.stringify(prev) !== JSON.stringify(v)) tr.className = 'changed';
    tr.innerHTML = `<td>${SUMMARY_LABELS[k] || k}</td><td class="v">${fmtSummary(k, v, run)}</td>`;
    tb.appendChild(tr);
  }
}

function updateDownloads(run) {
  const csv = $('#dl-csv');
  csv.href = `/api/runs/${run.run_id}/series.csv`;
  csv.download = `${run.run_id}.csv`;
  const js = $('#dl-json');
  if (js.dataset.url) URL.revokeObjectURL(js.dataset.url);
  js.dataset.url = URL.createObjectURL(new Blob([JSON.stringify(run, null, 1)], { type: 'application/json' }));
  js.href = js.dataset.url;
  js.download = `${run.run_id}.json`;
}

// ---- the rendered swing -------------------------------------------------------------------
function streamPosition() {
  const run = state.run;
  if (!run) return 0;
  const tb = run.frames.t_begin_s, span = run.frames.t_end_s - tb, hold = 0.4;
  const el = (performance.now() - state.streamStart) / 1000 * state.speed;
  const u = (state.streamT0 - tb + el) % (span + hold);
  return tb + Math.min(u, span);
}

function startStream(t0) {
  const run = state.run;
  if (!run) return;
  state.streamT0 = t0;
  state.streamStart = performance.now();
  const img = $('#stream');
  if (state.playing)
    img.src = `/api/runs/${run.run_id}/stream.mjpeg?fps=30&speed=${state.speed}&t0=${t0.toFixed(4)}`;
  else
    img.src = `/api/runs/${run.run_id}/frame.jpg?t=${t0.toFixed(4)}`;
}

function togglePlay() {
  const t = streamPosition();
  state.playing = !state.playing;
  const b = $('#play');
  b.textContent = state.playing ? 'Pause' : 'Play';
  b.setAttribute('aria-pressed', String(state.playing));
  startStream(t);
}

// ---- plots -----------------------------------------------------------------------------------
const COLORS = { sim: '#2882e1', desired: '#eb7d37', reference: '#444b5a', inertial: '#1faf64', torque: '#b4237a',
                 heel: '#d7288c', foot: '#2882e1', contact: '#d71919' };

// Vertical marks at the swing's events (heel contact is the floor-contact moment).
function eventMarks(getEvents) {
  return {
    hooks: {
      draw: [(u) => {
        const ev = getEvents();
        if (!ev) return;
        const ctx = u.ctx;
        ctx.save();
        const marks = [['toe-off', 0, '#888'], ['heel contact', ev.heel_contact_s - ev.toe_off_s, COLORS.contact]];
        if (ev.floor_contact_s !== null && ev.floor_contact_s !== undefined) marks.push(['floor contact', ev.floor_contact_s - ev.toe_off_s, '#e08a00']);
        for (const [name, t, color] of marks) {
          if (t === undefined || t === null || Number.isNaN(t)) continue;
          const x = u.valToPos(t, 'x', true);
          ctx.strokeStyle = color;
          ctx.setLineDash([5, 4]);
          ctx.lineWidth = 1.5 * devicePixelRatio;
          ctx.beginPath();
          ctx.moveTo(x, u.bbox.top);
          ctx.lineTo(x, u.bbox.top + u.bbox.height);
          ctx.stroke();
          ctx.setLineDash([]);
          ctx.fillStyle = color;
          ctx.font = `${11 * devicePixelRatio}px sans-serif`;
          ctx.textAlign = name === 'toe-off' ? 'left' : 'right';
          const row = name === 'floor contact' ? 26 : 12;
          ctx.fillText(name, x + (name === 'toe-off' ? 4 : -4) * devicePixelRatio, u.bbox.top + row * devicePixelRatio);
        }
        ctx.restore();
      }],
    },
  };
}

function plotWidth(el) { return Math.max(300, el.clientWidth - 4); }

function makePlot(el, title, yLabel, series, extra = {}) {
  const opts = {
    title, width: plotWidth(el), height: 210,
    scales: { x: { time: false } },
    axes: [{ label: 't since toe-off [s]' }, { label: yLabel, size: 60 }],
    series: [{ label: 't [s]' }, ...series],
    legend: { live: true },
    plugins: [eventMarks(() => state.run && state.run.events)],
    ...extra,
  };
  return new uPlot(opts, [[], ...series.map(() => [])], el);
}

function ensurePlots() {
  if (state.plots.knee || typeof uPlot === 'undefined') return;
  state.plots.knee = makePlot($('#plot-knee'), 'Knee angle q3 (2π = straight)', 'rad', [
    { label: 'simulated', stroke: COLORS.sim, width: 2 },
    { label: 'desired', stroke: COLORS.desired, dash: [6, 4] },
    { label: 'measured', stroke: COLORS.reference },
    { label: 'inertial', stroke: COLORS.inertial, dash: [2, 3] },
  ]);
  state.plots.torque = makePlot($('#plot-torque'), 'Knee torque', 'N m', [
    { label: 'τ, Eq. (21)', stroke: COLORS.torque, width: 2 },
    { label: 'damping, Eq. (20)', stroke: '#888', dash: [4, 3] },
  ]);
  state.plots.clearance = makePlot($('#plot-clearance'), 'Clearance above the floor', 'm', [
    { label: 'heel', stroke: COLORS.heel, width: 2 },
    { label: 'toe', stroke: COLORS.desired },
    { label: 'foot (Bullet)', stroke: COLORS.foot },
  ]);
}

function col(run, name) { return (run.series[name] || []).map((v) => (v === null ? null : v)); }

function renderPlots(run) {
  ensurePlots();
  if (!state.plots.knee) return;
  const t = col(run, 't_since_toe_off_s');
  state.plots.knee.setData([t, col(run, 'q3_rad'), col(run, 'q3d_rad'), col(run, 'q3_ref_rad'), col(run, 'q3_inertial_rad')]);
  state.plots.torque.setData([t, col(run, 'knee_torque_Nm'), col(run, 'damping_torque_Nm')]);
  state.plots.clearance.setData([t, col(run, 'heel_clearance_m'), col(run, 'toe_clearance_m'), col(run, 'foot_clearance_m')]);
}

// ---- what-if sweeps -------------------------------------------------------------------------
const SWEEP_METRICS = [
  ['sweep-clearance', 'min_foot_clearance_m', 'Minimum foot clearance', 'm'],
  ['sweep-knee', 'knee_angle_at_heel_contact_rad', 'Knee at heel contact (2π = extended)', 'rad'],
  ['sweep-torque', 'peak_knee_torque_Nm', 'Peak knee torque', 'N m'],
  ['sweep-work', 'knee_work_J', 'Knee net work', 'J'],
];

function paramByName(name) { return state.params.find((p) => p.name === name); }

function setupSweepForm() {
  const sel = $('#sweep-param');
  sel.innerHTML = '';
  for (const n of state.sweepable) sel.add(new Option(n, n));
  sel.value = state.sweepable.includes('prosthesis.mass_kg') ? 'prosthesis.mass_kg' : state.sweepable[0];
  sel.addEventListener('change', sweepDefaults);
  sweepDefaults();
}

function sweepDefaults() {
  const p = paramByName($('#sweep-param').value);
  const numeric = p && p.type === 'number';
  for (const id of ['#sweep-from', '#sweep-to', '#sweep-steps']) $(id).disabled = !numeric;
  if (!numeric) return;
  let lo = p.min, hi = p.max;
  if (p.name === 'prosthesis.mass_kg') { lo = 0.5; hi = 3.0; }
  else if (p.name === 'cadence_spm') { lo = Math.max(p.min, 85); hi = Math.min(p.max, 130); }
  else {
    const d = p.default ?? p.typical;
    lo = Math.max(p.min, d * 0.5);
    hi = Math.min(p.slider_max ?? p.max, d * 1.5 || p.max);
  }
  $('#sweep-from').value = fmt(lo);
  $('#sweep-to').value = fmt(hi);
}

function sweepValues() {
  const p = paramByName($('#sweep-param').value);
  if (p.type !== 'number') return p.choices.slice();
  const a = Number($('#sweep-from').value), b = Number($('#sweep-to').value);
  const n = Math.max(2, Math.min(32, Math.round(Number($('#sweep-steps').value) || 6)));
  return Array.from({ length: n }, (_, i) => Number((a + (b - a) * i / (n - 1)).toPrecision(6)));
}

async function runSweep() {
  const param = $('#sweep-param').value;
  const values = sweepValues();
  const base = requestBody();
  const parts = param.split('.');
  if (parts.length === 2 && base[parts[0]]) delete base[parts[0]][parts[1]];
  else delete base[param];
  $('#sweep-run').disabled = true;
  $('#sweep-status').textContent = `running ${values.length} simulations…`;
  try {
    const t0 = performance.now();
    const res = await api('POST', '/api/sweep', { parameter: param, values, base });
    state.sweep = res;
    state.sweepCount += 1;
    const failed = res.results.filter((r) => r.error).length;
    $('#sweep-status').textContent = `${values.length} runs in ${((performance.now() - t0) / 1000).toFixed(1)} s` +
      (failed ? ` · ${failed} failed` : '');
    renderSweep(res);
    showError(null);
  } catch (err) {
    $('#sweep-status').textContent = '';
    showError(err);
  } finally {
    $('#sweep-run').disabled = false;
  }
}

function renderSweep(res) {
  const numeric = res.values.every((v) => typeof v === 'number');
  const xs = numeric ? res.values : res.values.map((_, i) => i);
  const xLabel = `${res.parameter}${res.unit ? ` [${res.unit}]` : ''}`;
  for (const [id, key, title, unit] of SWEEP_METRICS) {
    const el = document.getElementById(id);
    const ys = res.results.map((r) => (r.summary && r.summary[key] !== undefined ? r.summary[key] : null));
    if (state.plots[id]) { state.plots[id].destroy(); el.innerHTML = ''; }
    state.plots[id] = new uPlot({
      title, width: Math.max(240, el.clientWidth - 4), height: 180,
      scales: { x: { time: false } },
      axes: [{ label: xLabel, values: numeric ? undefined : (u, ticks) => ticks.map((t) => res.values[t] ?? '') },
             { label: unit, size: 56 }],
      series: [{ label: res.parameter }, { label: key, stroke: COLORS.sim, width: 2, points: { size: 7, fill: COLORS.sim } }],
      legend: { show: false },
    }, [xs, ys], el);
  }
  const keys = res.summary_keys || Object.keys((res.results.find((r) => r.summary) || {}).summary || {});
  const lines = [[res.parameter, 'run_id', ...keys].join(',')];
  const cell = (v) => (v === null || v === undefined ? '' : v === false ? 'none' : typeof v === 'object' ? `${v.point} ${v.phase}` : v);
  for (const r of res.results) lines.push([r.value, r.run_id || '', ...keys.map((k) => cell(r.summary ? r.summary[k] : ''))].join(','));
  const a = $('#dl-sweep');
  if (a.dataset.url) URL.revokeObjectURL(a.dataset.url);
  a.dataset.url = URL.createObjectURL(new Blob([lines.join('\n') + '\n'], { type: 'text/csv' }));
  a.href = a.dataset.url;
  a.hidden = false;
}

// ---- batch jobs ------------------------------------------------------------------------------
async function submitJob() {
  const status = $('#job-status');
  let spec;
  try {
    spec = JSON.parse($('#job-spec').value);
  } catch (e) {
    status.textContent = 'the spec is not valid JSON: ' + e.message;
    return;
  }
  try {
    const r = await api('POST', '/api/jobs', spec);
    state.lastJob = r.job_id;
    status.textContent = `job ${r.job_id}: ${r.runs} runs queued`;
    await refreshJobs();
  } catch (err) {
    status.textContent = err.message + (err.api && err.api.field ? ` (${err.api.field})` : '');
  }
}

function jobRow(j) {
  const tr = document.createElement('tr');
  tr.dataset.job = j.job_id;
  const cell = (text) => { const td = document.createElement('td'); td.textContent = text; tr.appendChild(td); return td; };
  cell(j.job_id);
  cell(j.name || '');
  cell(j.status + (j.failed_runs ? `, ${j.failed_runs} failed` : ''));
  const bar = document.createElement('progress');
  bar.max = j.total;
  bar.value = j.done;
  cell('').appendChild(bar);
  cell(`${j.done}/${j.total}`);
  const links = cell('');
  for (const ext of ['csv', 'json']) {
    const a = document.createElement('a');
    a.href = `/api/jobs/${j.job_id}/results.${ext}`;
    a.textContent = ext.toUpperCase();
    a.className = 'button';
    a.download = `job${j.job_id}.${ext}`;
    links.appendChild(a);
  }
  const act = cell('');
  if (j.status === 'running' || j.status === 'queued') {
    const b = document.createElement('button');
    b.type = 'button';
    b.textContent = 'Cancel';
    b.addEventListener('click', async () => { await api('DELETE', `/api/jobs/${j.job_id}`).catch(showError); refreshJobs(); });
    act.appendChild(b);
  }
  return tr;
}

async function refreshJobs() {
  clearTimeout(state.jobsTimer);
  let list;
  try {
    list = (await api('GET', '/api/jobs')).jobs;
  } catch (err) {
    $('#job-status').textContent = 'batch jobs are off on this server (start it with --db FILE)';
    $('#job-submit').disabled = true;
    return;
  }
  state.jobs = list;
  const body = $('#jobs tbody');
  body.replaceChildren(...list.slice(-10).reverse().map(jobRow));
  if (list.some((j) => j.status === 'running' || j.status === 'queued')) state.jobsTimer = setTimeout(refreshJobs, 500);
}

// ---- start -----------------------------------------------------------------------------------
async function refreshStatus() {
  try {
    const h = await api('GET', '/api/health');
    const s = $('#status');
    s.classList.remove('bad');
    s.textContent = `${h.trials} trials · ${h.fits.computed} fits · ${h.runs.stored} runs`;
  } catch (e) {
    $('#status').textContent = 'server unreachable';
    $('#status').classList.add('bad');
  }
}

function resetDefaults() {
  buildPanel();
  runSimulation();
}

async function start() {
  try {
    const [params, trials] = await Promise.all([api('GET', '/api/parameters'), api('GET', '/api/trials')]);
    state.params = params.parameters;
    state.sweepable = params.sweepable;
    state.summaryKeys = params.summary_keys;
    state.trials = trials.trials;
    buildPanel();
    setupSweepForm();
    $('#run').addEventListener('click', runSimulation);
    $('#reset').addEventListener('click', resetDefaults);
    $('#play').addEventListener('click', togglePlay);
    $('#speed').addEventListener('change', () => {
      const t = streamPosition();
      state.speed = Number($('#speed').value);
      startStream(t);
    });
    $('#sweep-run').addEventListener('click', runSweep);
    $('#job-submit').addEventListener('click', submitJob);
    refreshJobs();
    window.addEventListener('resize', () => {
      for (const [k, p] of Object.entries(state.plots)) p.setSize({ width: plotWidth(p.root.parentElement), height: p.height });
    });
    if (typeof uPlot === 'undefined') showError(new Error('uPlot is missing (vendor/uPlot.iife.min.js): run .ci/install-web.sh and rebuild'));
    await refreshStatus();
    await runSimulation();
  } catch (err) {
    showError(err);
    $('#status').textContent = 'server unreachable';
    $('#status').classList.add('bad');
  }
}

start();
