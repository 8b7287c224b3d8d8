// hexabio console page: setup form, live plots (Plotly, served by the console), ABORT,
// reports and earlier trials. The server sends SI; this page shows mm, deg, N and N*m.
'use strict';

const AXES = ['x', 'y', 'z', 'rx', 'ry', 'rz'];
const WINDOW_POINTS = 600;  // per trace: 30 s of the 20 Hz live series
const M_TO_MM = 1e3, RAD_TO_DEG = 180 / Math.PI;
const $ = (id) => document.getElementById(id);
let shipped = null;
let uploads = {protocol: [], load_protocol: [], rig: [], specimen: []};
let generation = null;     // the live data's trial; a new one resets the plots
let origin = null;         // stamp of the plots' t = 0, s
let lastTrialId = null, shownReportFor = null;
const counters = {batches: 0, samples: 0, since: performance.now(), rate: 0};

async function api(path, options) {
  const r = await fetch(path, options);
  const text = await r.text();
  let body;
  try { body = JSON.parse(text); } catch (e) { body = {error: text}; }
  return {ok: r.ok, status: r.status, body};
}

function fill(select, values, keep) {
  const old = keep ? select.value : null;
  select.innerHTML = '';
  for (const [value, label] of values) {
    const o = document.createElement('option');
    o.value = value; o.textContent = label;
    select.appendChild(o);
  }
  if (old && values.some(([v]) => v === old)) select.value = old;
}

function protocolKind() { return $('kind').value === 'load' ? 'load_protocol' : 'protocol'; }

function fillChoices() {
  const kind = $('kind').value;
  const up = (k) => uploads[k].map((u) => [u.ref, 'upload: ' + u.file]);
  fill($('protocol'), shipped.protocols[kind].map((p) => [p, p]).concat(up(protocolKind())));
  fill($('rig'), [['', 'default']].concat(shipped.rigs.map((r) => [r, r]), up('rig')), true);
  fill($('specimen'), [['', 'default']].concat(shipped.specimens.map((s) => [s, s]),
                                               up('specimen')), true);
  fill($('controller'), shipped.controllers[kind].map((c) => [c, c]));
  $('controller').value = shipped.default_controller[kind];
  fill($('preload'), shipped.preloads[kind].map((p) => [p, p]));
  fill($('clock'), shipped.clocks.map((c) => [c, c]), true);
  $('rig-row').hidden = $('rig-upload').hidden = kind === 'load';  // load-trial: default rig
  if (kind === 'position' && shipped.protocols.position.includes('demo')) {
    $('protocol').value = 'demo';
  }
}

function showError(id, text) {
  const el = $(id);
  el.textContent = text || '';
  el.hidden = !text;
}

async function upload(kind, input, errorId) {
  const file = input.files[0];
  if (!file) return;
  const data = await file.arrayBuffer();
  const r = await api(`/api/upload?kind=${kind}&name=${encodeURIComponent(file.name)}`,
                      {method: 'POST', body: data});
  if (r.body.ok) {
    uploads[kind].push(r.body);
    showError(errorId, '');
    fillChoices();
    const select = kind.endsWith('protocol') ? $('protocol') : $(kind);
    select.value = r.body.ref;
  } else {
    showError(errorId, r.body.error || 'invalid file');
  }
  input.value = '';
}

async function start() {
  showError('start-error', '');
  const request = {kind: $('kind').value, protocol: $('protocol').value,
                   rig: $('kind').value === 'load' ? '' : $('rig').value,
                   specimen: $('specimen').value, controller: $('controller').value,
                   preload: $('preload').value, clock: $('clock').value};
  const r = await api('/api/start', {method: 'POST', body: JSON.stringify(request),
                                     headers: {'Content-Type': 'application/json'}});
  if (!r.ok) { showError('start-error', r.body.error); return; }
  $('command').textContent = r.body.command;
  shownReportFor = null;
}

async function abort() {
  await api('/api/abort', {method: 'POST'});
}

// ---- plots ------------------------------------------------------------------------------
const layoutBase = {margin: {l: 50, r: 10, t: 26, b: 30}, showlegend: true,
                    legend: {orientation: 'h', y: -0.12, font: {size: 10}},
                    font: {size: 10}, uirevision: 'keep'};

function poseLayout() {
  const layout = {...layoutBase, title: {text: 'command vs measured (COR offset from home)',
                                         font: {size: 12}},
                  grid: {rows: 2, columns: 3, pattern: 'independent'}, showlegend: false};
  AXES.forEach((a, i) => {
    const n = i === 0 ? '' : i + 1;
    layout['yaxis' + n] = {title: {text: a + (i < 3 ? ' mm' : ' deg')}};
    layout['xaxis' + n] = {title: {text: i >= 3 ? 't s' : ''}};
  });
  return layout;
}

function poseTraces() {
  const traces = [];
  AXES.forEach((a, i) => {
    const n = i === 0 ? '' : i + 1;
    traces.push({x: [], y: [], name: a + ' command', mode: 'lines', xaxis: 'x' + n,
                 yaxis: 'y' + n, line: {color: '#2186eb', width: 1.5}});
    traces.push({x: [], y: [], name: a + ' measured', mode: 'lines', xaxis: 'x' + n,
                 yaxis: 'y' + n, line: {color: '#e12d39', width: 1, dash: 'dot'}});
  });
  return traces;
}

function lineTraces(names, extra) {
  return names.map((n, i) => ({x: [], y: [], name: n, mode: 'lines', ...(extra ? extra(i) : {})}));
}

function resetPlots(state) {
  const margin = (state && state.backlash_margin) || 0;
  Plotly.react('plot-pose', poseTraces(), poseLayout(), {displayModeBar: false});
  Plotly.react('plot-wrench', lineTraces(['fx N', 'fy N', 'fz N', 'mx N*m', 'my N*m', 'mz N*m'],
    (i) => (i >= 3 ? {yaxis: 'y2', line: {dash: 'dot'}} : {})),
    {...layoutBase, title: {text: 'load at the COR (specimen/wrench)', font: {size: 12}},
     yaxis: {title: {text: 'N'}}, yaxis2: {title: {text: 'N*m'}, overlaying: 'y', side: 'right'}},
    {displayModeBar: false});
  Plotly.react('plot-legs', lineTraces(['leg 1', 'leg 2', 'leg 3', 'leg 4', 'leg 5', 'leg 6',
                                        'redundant']),
    {...layoutBase, title: {text: `leg forces (legs/state); band: |f| < ${margin} N, the ` +
                                  "preload's minimum leg force", font: {size: 12}},
     yaxis: {title: {text: 'N'}},
     shapes: [{type: 'rect', xref: 'paper', x0: 0, x1: 1, y0: -margin, y1: margin,
               fillcolor: 'rgba(240,180,41,0.25)', line: {width: 0}}]},
    {displayModeBar: false});
  Plotly.react('plot-preload', lineTraces(['redundant force demand N', 'min margin N']),
    {...layoutBase, title: {text: 'preload solution (preload/solution)', font: {size: 12}},
     yaxis: {title: {text: 'N'}}}, {displayModeBar: false});
  const loadTraces = [];
  AXES.forEach((a, i) => {
    loadTraces.push({x: [], y: [], name: a + ' target', mode: 'lines'});
    loadTraces.push({x: [], y: [], name: a + ' measured', mode: 'lines', line: {dash: 'dot'}});
  });
  Plotly.react('plot-load', loadTraces,
    {...layoutBase, title: {text: 'load control (load_control/status): target vs measured',
                            font: {size: 12}}, yaxis: {title: {text: 'N, N*m or m, rad'}}},
    {displayModeBar: false});
  $('load-status').innerHTML = '';
}

function xs(t) { return t.map((s) => (s === null ? null : s - (origin || 0))); }
function column(v, j, scale) { return v.map((row) => (row[j] === null ? null : row[j] * scale)); }

// Batches arrive at ~10 Hz; drawing is at most RENDER_MIN_MS apart and never takes more
// than a third of the page's time (a redraw of the six-axis figure costs tens of ms in
// software rendering), so the page stays responsive on a loaded host.
const RENDER_MIN_MS = 250;
let pending = {};          // plot id -> trace index -> {x: [], y: []}
let renderCost = 0;        // ms of the last draw

function extend(div, series, columns) {
  // columns: [[trace index, column, scale], ...]
  if (!series) return;
  const x = xs(series.t);
  const plot = pending[div] || (pending[div] = {});
  for (const [trace, j, scale] of columns) {
    const p = plot[trace] || (plot[trace] = {x: [], y: []});
    p.x.push(...x); p.y.push(...column(series.v, j, scale));
    if (p.x.length > WINDOW_POINTS) {  // more than the window: only its end is drawn
      p.x.splice(0, p.x.length - WINDOW_POINTS); p.y.splice(0, p.y.length - WINDOW_POINTS);
    }
  }
  counters.samples += series.t.length;
}

function render() {
  const started = performance.now();
  for (const [div, traces] of Object.entries(pending)) {
    const index = Object.keys(traces).map(Number);
    if (!index.length) continue;
    Plotly.extendTraces(div, {x: index.map((i) => traces[i].x), y: index.map((i) => traces[i].y)},
                        index, WINDOW_POINTS);
  }
  pending = {};
  renderCost = performance.now() - started;
  setTimeout(render, Math.max(RENDER_MIN_MS, 3 * renderCost));
}

function applySeries(s) {
  const pose = [];
  AXES.forEach((a, i) => pose.push([2 * i, i, i < 3 ? M_TO_MM : RAD_TO_DEG]));
  extend('plot-pose', s.command, pose);
  extend('plot-pose', s.measured, pose.map(([t, j, k]) => [t + 1, j, k]));
  extend('plot-wrench', s.wrench, AXES.map((a, i) => [i, i, 1]));
  extend('plot-legs', s.legs, [0, 1, 2, 3, 4, 5, 6].map((i) => [i, i, 1]));
  extend('plot-preload', s.preload, [[0, 0, 1], [1, 1, 1]]);
  extend('plot-load', s.load_target, AXES.map((a, i) => [2 * i, i, 1]));
  extend('plot-load', s.load_measured, AXES.map((a, i) => [2 * i + 1, i, 1]));
}

// ---- state, log, progress ---------------------------------------------------------------
function logLine(e) {
  const li = document.createElement('li');
  const t = e.stamp === null || e.stamp === undefined ? '' :
    `[${(e.stamp - (origin || 0)).toFixed(3)} s] `;
  if (e.kind === 'fault') {
    li.className = e.severity === 'FAULT' ? 'fault' : 'warn';
    li.textContent = `${t}${e.severity} ${e.code} ${e.source}` +
      `${e.field ? ' (' + e.field + ')' : ''}: ${e.message}`;
  } else if (e.kind === 'event') {
    li.textContent = `${t}event ${e.event} ${e.phase || ''}` +
      `${e.cycle ? ' cycle ' + e.cycle : ''} ${e.message || ''}`;
  } else {
    li.className = e.kind;
    li.textContent = `${t}${e.source}: ${e.message}`;
  }
  $('log').appendChild(li);
  $('log').scrollTop = $('log').scrollHeight;
}

function applyState(state, progress, status) {
  const fault = state.fault;
  $('fault-banner').hidden = !fault;
  $('fault-banner').textContent = fault ? 'FAULT: ' + fault : '';
  const hold = state.command_mode === 'HOLD' && state.held_at !== undefined;
  $('hold-banner').hidden = !hold;
  $('hold-banner').textContent = hold ?
    `HOLD: leg_servo holds the legs (legs/command MODE_HOLD since t = ` +
    `${(state.held_at - (origin || 0)).toFixed(3)} s); rig ${state.rig_status || '?'}` : '';
  const p = progress || {};
  $('progress-bar').style.width = `${100 * (p.fraction || 0)}%`;
  const running = status && status.running;
  let text = '';
  if (status && status.trial) {
    text = `${p.t.toFixed(1)} / ${p.total.toFixed(1)} s`;
    if (running && p.left_wall !== null && p.left_wall !== undefined) {
      text += `, ~${Math.ceil(p.left_wall)} s left`;
    }
  }
  $('progress-text').textContent = text;
  const pill = $('trial-state');
  if (!status || !status.trial) { pill.textContent = 'idle'; pill.className = 'pill'; }
  else if (running) {
    pill.textContent = `running ${status.trial.protocol}` + (p.aborted ? ' (ABORT sent)' : '');
    pill.className = 'pill running';
  } else {
    const code = status.trial.returncode;
    pill.textContent = `finished ${status.trial.protocol}: exit ${code}`;
    pill.className = 'pill ' + (code === 0 ? 'valid' : 'invalid');
  }
  if (state.load_modes) {
    $('load-status').innerHTML = '<tr><th>DOF</th>' + AXES.map((a) => `<th>${a}</th>`).join('') +
      '</tr><tr><td>mode</td>' + state.load_modes.map((m) => `<td>${m}</td>`).join('') +
      `</tr><tr><td>active</td><td colspan="6">${state.load_active}</td></tr>`;
  }
  $('live-info').textContent = `live: ${counters.rate.toFixed(1)} batches/s, drawn in ` +
    `${renderCost.toFixed(0)} ms` +
    (state.preload_status ? `; preload ${state.preload_status}` +
     (state.preload_message ? ': ' + state.preload_message : '') : '') +
    (state.command_mode ? `; legs/command ${state.command_mode}` : '');
}

function onBatch(batch) {
  counters.batches += 1;
  const now = performance.now();
  if (now - counters.since > 2000) {
    counters.rate = 1000 * counters.batches / (now - counters.since);
    counters.batches = 0; counters.since = now;
  }
  if (batch.generation !== generation) {
    generation = batch.generation;
    origin = null;
    pending = {};
    $('log').innerHTML = '';
    resetPlots(batch.state);
  }
  if (origin === null && batch.progress && batch.progress.origin !== null) {
    origin = batch.progress.origin;
  }
  if (origin !== null) applySeries(batch.series);
  batch.log.forEach(logLine);
  applyState(batch.state, batch.progress, batch.status);
  const st = batch.status;
  if (st && st.trial) {
    if (st.trial.id !== lastTrialId) { lastTrialId = st.trial.id; shownReportFor = null; }
    $('command').textContent = st.trial.command;
    if (!st.running && st.trial.reports.length && shownReportFor !== st.trial.id) {
      shownReportFor = st.trial.id;
      openReport(st.trial.reports[0]);
      loadTrials();
    }
  }
}

function connectLive() {
  const source = new EventSource('/api/live');
  source.onmessage = (m) => onBatch(JSON.parse(m.data));
  source.onerror = () => { source.close(); setTimeout(connectLive, 1000); };
}

// ---- reports and trials -----------------------------------------------------------------
function fmt(v) {
  if (v === null || v === undefined) return '-';
  return Math.abs(v) >= 100 ? v.toFixed(1) : v.toPrecision(3);
}

async function openReport(dir) {
  const r = await api(`/api/report?dir=${encodeURIComponent(dir)}`);
  const box = $('report');
  if (!r.ok) { box.textContent = r.body.error; return; }
  const rep = r.body.report, run = rep.run || {};
  const verdict = rep.valid === false ? 'INVALID' : 'valid';
  const aborted = run.aborted ? `aborted: ${run.aborted}` : '';
  const head = `<p><b>${dir}</b>: <span id="report-verdict" class="${rep.valid === false ?
    'bad' : 'ok'}">${verdict}</span> <span id="report-aborted" class="bad">${aborted}</span></p>`;
  const reasons = (rep.invalid_reasons || []).map((x) => `<li>${x}</li>`).join('');
  const units = r.body.rms.units;
  const rows = r.body.rms.rows.map(([label, v]) => `<tr><td>${label}</td>` +
    AXES.map((a) => `<td>${fmt(v[a])}</td>`).join('') + '</tr>').join('');
  const table = `<table id="rms-table"><thead><tr><th></th>` +
    AXES.map((a) => `<th>${a} (${units[a]})</th>`).join('') + `</tr></thead><tbody>${rows}` +
    '</tbody></table>';
  const q = `dir=${encodeURIComponent(dir)}`;
  const links = `<p><a id="download-report" href="/api/file?${q}&name=report.json&download=1">` +
    'report.json</a>' + (r.body.has_bag ? ` | <a id="download-bag" href="/api/bag?${q}">bag ` +
    '(tar)</a>' : '') + '</p>';
  const plots = r.body.plots.map((p) =>
    `<img alt="${p}" src="/api/file?${q}&name=${encodeURIComponent(p)}">`).join('');
  box.innerHTML = head + (reasons ? `<ul class="bad">${reasons}</ul>` : '') + table + links +
    plots;
}

async function loadTrials() {
  const r = await api('/api/trials');
  if (!r.ok) return;
  const body = $('trials').querySelector('tbody');
  body.innerHTML = '';
  for (const t of r.body) {
    const tr = document.createElement('tr');
    const result = t.error ? t.error : (t.aborted ? 'aborted' : (t.valid === false ?
      'invalid' : 'valid'));
    tr.innerHTML = `<td>${t.dir}</td><td>${t.protocol || ''}</td><td>${t.controller || ''}` +
      `</td><td>${t.clock || ''}</td><td>${result}</td><td><button>open</button></td>`;
    tr.querySelector('button').onclick = () => openReport(t.dir);
    body.appendChild(tr);
  }
}

async function init() {
  shipped = (await api('/api/shipped')).body;
  fillChoices();
  $('kind').onchange = fillChoices;
  $('protocol-file').onchange = () => upload(protocolKind(), $('protocol-file'),
                                             'protocol-error');
  $('rig-file').onchange = () => upload('rig', $('rig-file'), 'rig-error');
  $('specimen-file').onchange = () => upload('specimen', $('specimen-file'), 'specimen-error');
  $('start').onclick = start;
  $('abort').onclick = abort;
  $('refresh-trials').onclick = loadTrials;
  resetPlots({});
  render();
  connectLive();
  loadTrials();
}

init();
