// MGAXOS operator console: the page. It draws what the server sends (link frames from the
// project's own forward kinematics, the TPIK status) and sends requests over one websocket.
// Every control action is validated again by the server (mgaxos_trajectory/console/protocol.py)
// and then by the nodes; a held jog is repeated every ~25 ms and stopped on release, on
// losing focus and on a lost connection (the server's watchdog stops it too).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const api = { ready: false, frames: 0, connected: false, lastState: null, bars: [],
  replies: [], hello: null };
window.mgaxosConsole = api;

// ---------------------------------------------------------------- token
function readToken() {
  const m = /(?:^|[#&])token=([^&]+)/.exec(location.hash);
  if (m) sessionStorage.setItem('mgaxos-token', decodeURIComponent(m[1]));
  return sessionStorage.getItem('mgaxos-token') || '';
}
$('token').value = readToken();
$('token').addEventListener('change', () => sessionStorage.setItem('mgaxos-token', $('token').value));
const token = () => $('token').value || undefined;

// ---------------------------------------------------------------- log
function log(text, cls) {
  const div = document.createElement('div');
  div.textContent = `${new Date().toLocaleTimeString()} ${text}`;
  if (cls) div.className = cls;
  const box = $('log');
  box.prepend(div);
  while (box.childNodes.length > 30) box.lastChild.remove();
}

// ---------------------------------------------------------------- websocket
let ws = null;
let nextId = 1;
function send(obj) {
  if (!ws || ws.readyState !== WebSocket.OPEN) return false;
  obj.id = nextId++;
  if (obj.type !== 'ping' && obj.type !== 'hello') obj.token = token();
  ws.send(JSON.stringify(obj));
  return true;
}
function connect() {
  ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  ws.onopen = () => { api.connected = true; setPill('conn', 'connected', 'ok'); };
  ws.onclose = () => {
    api.connected = false; stopJog(false);
    setPill('conn', 'disconnected: retrying', 'bad');
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === 'state') onState(msg);
    else if (msg.type === 'reply') onReply(msg);
    else if (msg.type === 'pong') rtt.push(performance.now() - msg.t);
    else if (msg.type === 'hello') onHello(msg);
  };
}
const rtt = [];
setInterval(() => {
  send({ type: 'ping', t: performance.now() });
  if (rtt.length && api.connected) {
    const last = rtt[rtt.length - 1];
    setPill('conn', `connected · ${last.toFixed(1)} ms`, 'ok');
    if (rtt.length > 20) rtt.shift();
  }
}, 1000);

function onHello(msg) {
  api.hello = msg;
  $('token-box').hidden = !msg.token_required;
  if (!msg.three) showViewError('three.js is not installed: run `npm ci` in src/mgaxos_trajectory/web and rebuild (docs/console.md).');
  jogPeriod = 1000 * (msg.jog.repeat_period || 0.025);
}
function onReply(msg) {
  api.replies.push(msg);
  if (api.replies.length > 50) api.replies.shift();
  log(msg.message, msg.ok ? 'ok' : 'err');
}
function setPill(id, text, cls) {
  const el = $(id);
  el.textContent = text;
  el.className = 'pill' + (cls ? ' ' + cls : '');
}

// ---------------------------------------------------------------- 3D view
THREE.Object3D.DEFAULT_UP.set(0, 0, 1); // the base frame is z-up: draw in it directly
const canvas = $('canvas');
// A software rasterizer (SwiftShader, llvmpipe: no GPU) gets no multisampling, which costs it
// most of its frame time; a GPU gets antialiasing.
function glRenderer() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2');
    const ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
    return ext ? String(gl.getParameter(ext.UNMASKED_RENDERER_WEBGL)) : '';
  } catch (e) { return ''; }
}
api.glRenderer = glRenderer();
api.software = /swiftshader|llvmpipe|software/i.test(api.glRenderer);
const renderer = new THREE.WebGLRenderer({ canvas, antialias: !api.software });
renderer.setPixelRatio(api.software ? 1 : (window.devicePixelRatio || 1));
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x161b22);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 20);
camera.up.set(0, 0, 1);
camera.position.set(0.75, -1.55, 0.45);
const controls = new OrbitControls(camera, canvas);
controls.target.set(-0.2, -0.3, -0.12);
controls.update();
scene.add(new THREE.HemisphereLight(0xdfe8ff, 0x30353d, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.4);
sun.position.set(1, -2, 3);
scene.add(sun);
const grid = new THREE.GridHelper(2, 20, 0x3b4654, 0x262e38);
grid.rotation.x = Math.PI / 2; // into the x-y plane
grid.position.z = -0.6;
scene.add(grid);
const baseAxes = new THREE.AxesHelper(0.12);
scene.add(baseAxes);

const root = new THREE.Group(); // the arm, in the base frame mgaxos_base
scene.add(root);
const matLink = new THREE.MeshStandardMaterial({ color: 0xc9d4e3, roughness: 0.45, metalness: 0.25 });
const matJoint = new THREE.MeshStandardMaterial({ color: 0x5d6b7e, roughness: 0.5 });
const matHandle = new THREE.MeshStandardMaterial({ color: 0xff9f1c, roughness: 0.4 });
const matTarget = new THREE.MeshStandardMaterial({ color: 0x4aa3ff, transparent: true, opacity: 0.55 });
const matPoint = new THREE.MeshStandardMaterial({ color: 0xb47cff });
const sphereGeo = new THREE.SphereGeometry(1, 20, 14);
const cylGeo = new THREE.CylinderGeometry(1, 1, 1, 16); // axis +y, unit length
const joints = []; // spheres at the D-H frame origins o_0..o_8
for (let i = 0; i < 9; i++) {
  const s = new THREE.Mesh(sphereGeo, i === 0 ? matJoint : matJoint);
  s.scale.setScalar(i === 0 ? 0.02 : 0.022);
  s.userData.frame = i;
  root.add(s); joints.push(s);
}
const links = []; // o_i -> o_(i+1), and o_8 -> p_h
for (let i = 0; i < 9; i++) {
  const c = new THREE.Mesh(cylGeo, i === 8 ? matHandle : matLink);
  root.add(c); links.push(c);
}
const axes = []; // joint axes z_i (short discs)
for (let i = 1; i < 9; i++) {
  const c = new THREE.Mesh(cylGeo, matJoint);
  c.scale.set(0.026, 0.012, 0.026);
  root.add(c); axes.push(c);
}
const handle = new THREE.Mesh(sphereGeo, matHandle);
handle.scale.setScalar(0.02);
root.add(handle);
const handleTriad = new THREE.AxesHelper(0.09);
root.add(handleTriad);
const target = new THREE.Mesh(sphereGeo, matTarget);
target.scale.setScalar(0.028);
root.add(target);
const targetTriad = new THREE.AxesHelper(0.13);
targetTriad.material.transparent = true; targetTriad.material.opacity = 0.6;
root.add(targetTriad);
const swLine = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3()]),
  new THREE.LineDashedMaterial({ color: 0xb47cff, dashSize: 0.03, gapSize: 0.018 }));
root.add(swLine);
const pointS = new THREE.Mesh(sphereGeo, matPoint); pointS.scale.setScalar(0.014); root.add(pointS);
const pointW = new THREE.Mesh(sphereGeo, matPoint); pointW.scale.setScalar(0.014); root.add(pointW);

const Y = new THREE.Vector3(0, 1, 0);
function placeCylinder(mesh, a, b, radius) {
  const d = new THREE.Vector3().subVectors(b, a);
  const len = d.length();
  mesh.visible = len > 1e-6;
  if (!mesh.visible) return;
  mesh.position.copy(a).addScaledVector(d, 0.5);
  mesh.quaternion.setFromUnitVectors(Y, d.divideScalar(len));
  mesh.scale.set(radius, len, radius);
}
const vec = (p) => new THREE.Vector3(p[0], p[1], p[2]);
function rotationMatrix4(R, p) { // R rows (3x3), p position
  return new THREE.Matrix4().set(R[0][0], R[0][1], R[0][2], p[0], R[1][0], R[1][1], R[1][2], p[1],
    R[2][0], R[2][1], R[2][2], p[2], 0, 0, 0, 1);
}

let drawnArm = null;
function drawArm(arm) {
  const F = arm.frames; // 9 x 16 row-major
  const o = F.map((m) => new THREE.Vector3(m[3], m[7], m[11]));
  for (let i = 0; i < 9; i++) joints[i].position.copy(o[i]);
  for (let i = 0; i < 8; i++) placeCylinder(links[i], o[i], o[i + 1], 0.014);
  placeCylinder(links[8], o[8], vec(arm.handle), 0.011);
  for (let i = 1; i < 9; i++) {
    const m = F[i];
    const z = new THREE.Vector3(m[2], m[6], m[10]);
    const disc = axes[i - 1];
    disc.position.copy(o[i]);
    disc.quaternion.setFromUnitVectors(Y, z);
  }
  handle.position.copy(vec(arm.handle));
  handleTriad.matrixAutoUpdate = false;
  handleTriad.matrix.copy(rotationMatrix4(arm.handle_rotation, arm.handle));
  // shoulder-wrist axis, drawn 25 % past S and W
  const S = vec(arm.shoulder), W = vec(arm.wrist);
  const d = new THREE.Vector3().subVectors(W, S);
  swLine.geometry.setFromPoints([S.clone().addScaledVector(d, -0.25), W.clone().addScaledVector(d, 0.25)]);
  swLine.computeLineDistances();
  pointS.position.copy(S); pointW.position.copy(W);
  drawnArm = arm;
}
function drawTarget(t) {
  const on = !!(t && t.handle_position);
  target.visible = on; targetTriad.visible = on && !!t.handle_rotation;
  if (!on) return;
  target.position.copy(vec(t.handle_position));
  if (t.handle_rotation) {
    targetTriad.matrixAutoUpdate = false;
    targetTriad.matrix.copy(rotationMatrix4(t.handle_rotation, t.handle_position));
  }
}
// What the view shows, in the base frame, read back from the scene (the browser test compares
// these with the model's forward kinematics).
api.drawn = () => {
  if (!drawnArm) return null;
  scene.updateMatrixWorld(true);
  const inv = new THREE.Matrix4().copy(root.matrixWorld).invert();
  const at = (obj) => obj.getWorldPosition(new THREE.Vector3()).applyMatrix4(inv).toArray();
  const linkEnds = links.slice(0, 8).map((c) => {
    if (!c.visible) return null;
    const half = new THREE.Vector3(0, 0.5, 0);
    return [c.localToWorld(half.clone().negate()).applyMatrix4(inv).toArray(),
            c.localToWorld(half.clone()).applyMatrix4(inv).toArray()];
  });
  return { q: drawnArm.q, joints: joints.map(at), handle: at(handle), links: linkEnds,
           target: target.visible ? at(target) : null };
};

function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.floor(w * renderer.getPixelRatio()) || canvas.height !== Math.floor(h * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    dirty = true;
  }
}
// Drawn on demand: after a state message (30 Hz), an orbit/zoom and a resize, at most once
// per display frame; an idle view costs nothing (and leaves the main thread to the buttons).
let dirty = true;
const redraw = () => { dirty = true; };
controls.addEventListener('change', redraw);
window.addEventListener('resize', redraw);
function frame() {
  requestAnimationFrame(frame);
  resize();
  if (!dirty) return;
  dirty = false;
  renderer.render(scene, camera);
  api.frames++;
}
function showViewError(text) { const e = $('view-error'); e.textContent = text; e.hidden = false; }

// ---------------------------------------------------------------- status panel
const TASK_LABEL = { scapula: 'scapula ξ', handle_position: 'handle position',
  handle_rotation: 'handle rotation', sew: 'SEW φ' };
const LOG_LO = -3, LOG_HI = 1; // bar scale 1e-3 .. 10
const AT_BOUND = 1.02; // m_i <= 1.02 m_bar_i counts as at the bound (red)
const pct = (v) => (v === null || !(v > 0)) ? 0 : Math.max(0, Math.min(100, 100 * (Math.log10(v) - LOG_LO) / (LOG_HI - LOG_LO)));
const fmt = (v, d = 3) => (v === null || v === undefined) ? '–' : Number(v).toPrecision(d);

function renderBars(st) {
  const box = $('bars');
  if (box.childElementCount !== st.task_names.length) {
    box.innerHTML = '';
    st.task_names.forEach((name) => {
      const row = document.createElement('div');
      row.className = 'bar-row'; row.dataset.task = name;
      row.innerHTML = `<div class="bar-name">${TASK_LABEL[name] || name}<span class="badge act">on</span><span class="badge rec">R</span></div>
        <div class="bar-track"><div class="bar-band"></div><div class="bar-fill"></div><div class="bar-bound"></div></div>
        <div class="bar-value"></div>`;
      box.appendChild(row);
    });
  }
  api.bars = [];
  st.task_names.forEach((name, i) => {
    const row = box.children[i];
    const m = st.manipulability[i], b = st.manipulability_bound[i], w = st.transition_bound[i];
    const fill = row.querySelector('.bar-fill');
    const widthPct = pct(m), boundPct = pct(b), bandPct = pct(b + w);
    fill.style.width = widthPct + '%';
    const at = m !== null && m <= AT_BOUND * b; // "at the bound", as the README's results
    fill.className = 'bar-fill' + (at ? ' at' : (m !== null && m <= b + w ? ' band' : ''));
    row.querySelector('.bar-bound').style.left = `calc(${boundPct}% - 1px)`;
    const band = row.querySelector('.bar-band');
    band.style.left = boundPct + '%'; band.style.width = (bandPct - boundPct) + '%';
    row.querySelector('.bar-value').textContent = fmt(m);
    row.querySelector('.rec').className = 'badge rec' + (st.reconstructing[i] ? ' on' : '');
    row.querySelector('.act').className = 'badge act' + (st.task_active[i] ? ' on' : '');
    row.dataset.value = m; row.dataset.bound = b;
    api.bars.push({ task: name, value: m, bound: b, transition: w, widthPct, boundPct,
      reconstructing: st.reconstructing[i], atBound: at,
      fillClass: fill.className, fillWidth: fill.style.width });
  });
}

const STATE_CLASS = { tracking: 'ok', stopped: 'bad', error: 'bad' };
const stateClass = (name) => STATE_CLASS[String(name).toLowerCase()] || 'warn';
function onState(msg) {
  api.lastState = msg;
  if (msg.arm) drawArm(msg.arm);
  drawTarget(msg.target);
  redraw();
  const st = msg.status;
  if (st) {
    renderBars(st);
    setPill('tpik-state', `TPIK: ${st.state_name}`, stateClass(st.state_name));
    $('status-message').textContent = st.message || '';
    $('vel-scale').textContent = fmt(st.velocity_scale, 3);
    $('vel-sat').className = 'flag' + (st.velocity_saturated ? ' on' : '');
    $('joint-limit').className = 'flag' + (st.joint_limit_active ? ' on' : '');
    $('solve-time').textContent = (1000 * st.solve_time).toFixed(2) + ' ms';
    $('rejected').textContent = st.rejected_commands;
  } else {
    setPill('tpik-state', 'TPIK: no status', 'bad');
  }
  if (msg.arm) {
    const p = msg.arm.handle;
    $('handle-pos').textContent = p.map((v) => v.toFixed(3)).join(', ') + ' m';
    $('phi').textContent = msg.arm.sew_angle === null ? 'undef.' : (msg.arm.sew_angle * 180 / Math.PI).toFixed(1) + '°';
    $('xi').textContent = (msg.arm.q[0] * 180 / Math.PI).toFixed(1) + '°';
  }
  if (msg.joints_stale) setPill('tpik-state', 'no joint states', 'bad');
  setPill('source', `source: ${msg.source}${msg.jogging ? ' · jogging' : ''}`, msg.source === 'priming' ? 'warn' : '');
  api.ready = !!(msg.arm && st);
}

// ---------------------------------------------------------------- jog
let jogPeriod = 25;
let jogTimer = null, jogButton = null;
function jogMessage(btn) {
  const sign = Number(btn.dataset.sign);
  const m = { type: 'jog', linear: [0, 0, 0], angular: [0, 0, 0], sew: 0, scapula: 0,
    frame: $('jog-frame').value, speed: Number($('jog-speed').value) / 100 };
  if (btn.dataset.axis === 'linear' || btn.dataset.axis === 'angular') m[btn.dataset.axis][Number(btn.dataset.index)] = sign;
  else m[btn.dataset.axis] = sign;
  return m;
}
function startJog(btn) {
  stopJog(true);
  jogButton = btn; btn.classList.add('held');
  send(jogMessage(btn));
  jogTimer = setInterval(() => send(jogMessage(btn)), jogPeriod);
}
function stopJog(tell) {
  if (jogTimer === null) return;
  clearInterval(jogTimer); jogTimer = null;
  if (jogButton) jogButton.classList.remove('held');
  jogButton = null;
  if (tell) send({ type: 'jog_stop' });
}
document.querySelectorAll('button.jog').forEach((btn) => {
  btn.addEventListener('pointerdown', (ev) => { ev.preventDefault(); btn.setPointerCapture?.(ev.pointerId); startJog(btn); });
  for (const e of ['pointerup', 'pointercancel', 'lostpointercapture']) btn.addEventListener(e, () => stopJog(true));
});
window.addEventListener('blur', () => stopJog(true));
document.addEventListener('visibilitychange', () => { if (document.hidden) stopJog(true); });
$('jog-speed').addEventListener('input', () => { $('jog-speed-value').textContent = $('jog-speed').value + ' %'; });

// ---------------------------------------------------------------- buttons
$('stop').addEventListener('pointerdown', () => { stopJog(false); send({ type: 'stop' }); });
$('resume').addEventListener('click', () => send({ type: 'resume' }));
for (const a of ['start', 'stop', 'reset']) $(`scenario-${a}`).addEventListener('click', () => send({ type: 'scenario', action: a }));
$('goal-here').addEventListener('click', () => {
  const arm = api.lastState && api.lastState.arm;
  if (!arm) return;
  ['x', 'y', 'z'].forEach((k, i) => { $(`goal-${k}`).value = arm.handle[i].toFixed(3); });
});
$('goal-form').addEventListener('submit', (ev) => {
  ev.preventDefault();
  const p = ['x', 'y', 'z'].map((k) => $(`goal-${k}`).value);
  const goal = { type: 'goal' };
  if (p.every((v) => v !== '')) goal.handle_position = p.map(Number);
  if ($('goal-phi').value !== '') goal.sew_angle = Number($('goal-phi').value) * Math.PI / 180;
  if (!send(goal)) log('not connected', 'err');
});

connect();
requestAnimationFrame(frame);
