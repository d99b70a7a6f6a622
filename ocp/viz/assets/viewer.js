// The reorient viewer: a WebGL view of one or more plans (three.js), shared play/pause, time slider
// and speed, and the joint and attitude curves on plain canvases. Everything it shows is in the
// page's JSON data (written by ocp/viz/page.py): per plan and per frame, the world-frame link
// polylines and capsules, the reference body's origin and axes, the joint angles and rates and the
// attitude. Nothing is fetched: three.js is inlined in the page and imported from a Blob URL.

const source = document.getElementById("three-module").textContent;
const THREE = await import(URL.createObjectURL(new Blob([source], { type: "text/javascript" })));
const data = JSON.parse(document.getElementById("reorient-data").textContent);

const BODY = 0xc0392b, LINK = 0x2e6f9e, JOINT = 0xf4f4f4;
const AXIS_COLOURS = [0xd62728, 0x2ca02c, 0x1f77b4];
const SERIES = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                "#bcbd22", "#17becf"];
const UP = new THREE.Vector3(0, 1, 0);

function hasWebGL() {
  try {
    const c = document.createElement("canvas");
    return !!(c.getContext("webgl2") || c.getContext("webgl"));
  } catch (e) {
    return false;
  }
}

// One solid segment between two points: a cylinder and two spheres (a capsule, exactly).
class Segment {
  constructor(scene, material, radius, caps = true) {
    this.radius = radius;
    this.rod = new THREE.Mesh(Segment.cylinder, material);
    scene.add(this.rod);
    this.caps = caps ? [new THREE.Mesh(Segment.sphere, material), new THREE.Mesh(Segment.sphere, material)] : [];
    for (const cap of this.caps) {
      cap.scale.setScalar(radius);
      scene.add(cap);
    }
  }
  set(a, b) {
    const d = new THREE.Vector3().subVectors(b, a);
    const length = d.length();
    this.rod.position.addVectors(a, b).multiplyScalar(0.5);
    if (length > 1e-12) this.rod.quaternion.setFromUnitVectors(UP, d.divideScalar(length));
    this.rod.scale.set(this.radius, Math.max(length, 1e-9), this.radius);
    if (this.caps.length) {
      this.caps[0].position.copy(a);
      this.caps[1].position.copy(b);
    }
  }
}
Segment.cylinder = new THREE.CylinderGeometry(1, 1, 1, 20, 1, true);
Segment.sphere = new THREE.SphereGeometry(1, 20, 12);

function vec(arr, i = 0) {
  return new THREE.Vector3(arr[i], arr[i + 1], arr[i + 2]);
}

// The 3D view of one plan.
class PlanView {
  constructor(plan, host) {
    this.plan = plan;
    this.host = host;
    const reach = plan.reach;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xffffff);
    this.scene.add(new THREE.AmbientLight(0xffffff, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 2.2);
    sun.position.set(1, -2, 3);
    this.scene.add(sun);
    this.camera = new THREE.PerspectiveCamera(35, 1, reach / 100, reach * 100);
    this.camera.up.set(0, 0, 1);
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    host.appendChild(this.renderer.domElement);
    this.renderer.domElement.className = "view3d";

    const grid = new THREE.GridHelper(2.4 * reach, 12, 0xcccccc, 0xe6e6e6);
    grid.rotation.x = Math.PI / 2; // the grid lies in the world x-y plane (z up)
    grid.position.z = -1.05 * reach;
    this.scene.add(grid);

    const radius = plan.link_radius;
    const bodyMat = new THREE.MeshLambertMaterial({ color: BODY });
    const linkMat = new THREE.MeshLambertMaterial({ color: LINK });
    const jointMat = new THREE.MeshLambertMaterial({ color: JOINT });
    const capsuleMats = [new THREE.MeshLambertMaterial({ color: BODY, transparent: true, opacity: 0.55 }),
                         new THREE.MeshLambertMaterial({ color: LINK, transparent: true, opacity: 0.55 })];
    const hasCapsules = plan.capsule_radius.length > 0;
    // links: one segment between consecutive polyline points; thin skeletons when capsules are drawn too
    this.segments = plan.frames[0].p.map((pts, i) => {
      const out = [];
      for (let k = 0; k + 1 < pts.length / 3; k++) {
        out.push(new Segment(this.scene, i === 0 ? bodyMat : linkMat, hasCapsules ? radius / 3 : radius));
      }
      return out;
    });
    this.joints = plan.frames[0].p.map(() => {
      const m = new THREE.Mesh(Segment.sphere, jointMat);
      m.scale.setScalar(radius * 1.25);
      this.scene.add(m);
      return m;
    });
    this.capsules = plan.capsule_radius.map((r, c) =>
      new Segment(this.scene, capsuleMats[plan.capsule_link[c] === 0 ? 0 : 1], r));
    this.axes = AXIS_COLOURS.map((colour) => {
      const arrow = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), 1, colour,
                                          0.18 * plan.axis_length, 0.09 * plan.axis_length);
      this.scene.add(arrow);
      return arrow;
    });
    // the attitude trail: the tip of one body axis, scaled onto a sphere around the robot
    this.ring = 1.12 * reach;
    const n = plan.frames.length;
    this.trailPositions = new Float32Array(3 * n);
    plan.frames.forEach((f, k) => {
      const b = f.b;
      const a = plan.trail_axis;
      for (let c = 0; c < 3; c++) this.trailPositions[3 * k + c] = this.ring * b[3 + 3 * c + a];
    });
    const trailGeometry = new THREE.BufferGeometry();
    trailGeometry.setAttribute("position", new THREE.BufferAttribute(this.trailPositions, 3));
    this.trail = new THREE.Line(trailGeometry, new THREE.LineBasicMaterial({ color: 0x555555 }));
    this.scene.add(this.trail);
    this.tip = new THREE.Mesh(Segment.sphere, new THREE.MeshLambertMaterial({ color: AXIS_COLOURS[plan.trail_axis] }));
    this.tip.scale.setScalar(radius * 1.3);
    this.scene.add(this.tip);
    const target = vec(plan.target_axis).multiplyScalar(this.ring);
    const targetMark = new THREE.Mesh(Segment.sphere, new THREE.MeshBasicMaterial({ color: 0x000000 }));
    targetMark.scale.setScalar(radius * 0.9);
    targetMark.position.copy(target);
    this.scene.add(targetMark);
    const dash = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), target]),
                                new THREE.LineDashedMaterial({ color: 0x000000, dashSize: reach / 20, gapSize: reach / 30 }));
    dash.computeLineDistances();
    this.scene.add(dash);

    this.setView(plan.view);
    this.attachOrbit();
    this.resize();
  }

  setView(name) {
    const d = { top: [0, -1e-3, 1], side: [0, -1, 0.001], iso: [0.5, -0.866, 0.577] }[name] || [0.5, -0.866, 0.577];
    this.distance = this.distance || 4.4 * this.plan.reach;
    const v = new THREE.Vector3(...d).normalize();
    this.azimuth = Math.atan2(v.y, v.x);
    this.elevation = Math.asin(v.z);
    this.placeCamera();
  }

  placeCamera() {
    const ce = Math.cos(this.elevation);
    this.camera.position.set(this.distance * ce * Math.cos(this.azimuth), this.distance * ce * Math.sin(this.azimuth),
                             this.distance * Math.sin(this.elevation));
    this.camera.lookAt(0, 0, 0);
  }

  attachOrbit() {
    const el = this.renderer.domElement;
    let last = null;
    el.addEventListener("pointerdown", (e) => { last = [e.clientX, e.clientY]; el.setPointerCapture(e.pointerId); });
    el.addEventListener("pointerup", () => { last = null; });
    el.addEventListener("pointermove", (e) => {
      if (!last) return;
      this.azimuth -= 0.01 * (e.clientX - last[0]);
      this.elevation = Math.max(-1.55, Math.min(1.55, this.elevation + 0.01 * (e.clientY - last[1])));
      last = [e.clientX, e.clientY];
      this.placeCamera();
      this.render();
    });
    el.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.distance *= Math.exp(0.001 * e.deltaY);
      this.placeCamera();
      this.render();
    }, { passive: false });
  }

  resize() {
    const w = this.host.clientWidth || 400;
    const h = this.host.clientHeight || 300;
    this.renderer.setSize(w, h, true);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  // Frame index and blend weight of time t (linear between the drawn frames).
  locate(t) {
    const ts = this.plan.t;
    const last = ts.length - 1;
    if (t <= ts[0]) return [0, 0];
    if (t >= ts[last]) return [last, 0];
    let lo = 0, hi = last;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (ts[mid] <= t) lo = mid; else hi = mid;
    }
    return [lo, (t - ts[lo]) / (ts[lo + 1] - ts[lo])];
  }

  show(t) {
    const [k, w] = this.locate(t);
    const f0 = this.plan.frames[k];
    const f1 = this.plan.frames[Math.min(k + 1, this.plan.frames.length - 1)];
    const mix = (a, b, i) => new THREE.Vector3(a[i] + w * (b[i] - a[i]), a[i + 1] + w * (b[i + 1] - a[i + 1]),
                                               a[i + 2] + w * (b[i + 2] - a[i + 2]));
    f0.p.forEach((pts, i) => {
      const segs = this.segments[i];
      for (let s = 0; s < segs.length; s++) segs[s].set(mix(pts, f1.p[i], 3 * s), mix(pts, f1.p[i], 3 * s + 3));
      this.joints[i].position.copy(mix(pts, f1.p[i], pts.length - 3));
    });
    this.capsules.forEach((cap, c) => cap.set(mix(f0.c[c], f1.c[c], 0), mix(f0.c[c], f1.c[c], 3)));
    const origin = mix(f0.b, f1.b, 0);
    this.axes.forEach((arrow, c) => {
      const dir = new THREE.Vector3(f0.b[3 + c] + w * (f1.b[3 + c] - f0.b[3 + c]),
                                    f0.b[6 + c] + w * (f1.b[6 + c] - f0.b[6 + c]),
                                    f0.b[9 + c] + w * (f1.b[9 + c] - f0.b[9 + c])).normalize();
      arrow.position.copy(origin);
      arrow.setDirection(dir);
      arrow.setLength(this.plan.axis_length, 0.18 * this.plan.axis_length, 0.09 * this.plan.axis_length);
    });
    this.trail.geometry.setDrawRange(0, k + 1);
    const a = this.plan.trail_axis;
    this.tip.position.set(this.ring * f0.b[3 + a], this.ring * f0.b[6 + a], this.ring * f0.b[9 + a]);
    this.render();
    return k;
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }
}

// A small line plot on a canvas, with a time cursor.
class Plot {
  constructor(host, title, t, series, options = {}) {
    this.canvas = document.createElement("canvas");
    this.canvas.className = "plot";
    host.appendChild(this.canvas);
    this.title = title;
    this.t = t;
    this.series = series; // [{name, values, colour, dashed, width, alpha}]
    this.limits = options.limits || [];
    this.tEnd = options.tEnd || t[t.length - 1];
    let lo = Infinity, hi = -Infinity;
    for (const s of series) for (const v of s.values) if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    for (const v of this.limits) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!(hi > lo)) { lo -= 1; hi += 1; }
    const pad = 0.06 * (hi - lo);
    this.lo = lo >= 0 ? Math.max(0, lo - pad) : lo - pad; // a quantity never below zero (an error) keeps 0 as floor
    this.hi = hi + pad;
    [this.ticks, this.decimals] = roundTicks(this.lo, this.hi);
    this.canvas.dataset.ticks = JSON.stringify(this.ticks); // what the axis shows, readable from the page
    this.canvas.dataset.range = JSON.stringify([this.lo, this.hi]);
  }

  draw(cursor) {
    const c = this.canvas;
    const ratio = window.devicePixelRatio || 1;
    const w = c.clientWidth || 300, h = c.clientHeight || 150;
    if (c.width !== Math.round(w * ratio)) { c.width = Math.round(w * ratio); c.height = Math.round(h * ratio); }
    const g = c.getContext("2d");
    g.setTransform(ratio, 0, 0, ratio, 0, 0);
    g.clearRect(0, 0, w, h);
    const left = 46, right = 8, top = 18, bottom = 20;
    const x = (t) => left + (w - left - right) * t / this.tEnd;
    const y = (v) => top + (h - top - bottom) * (this.hi - v) / (this.hi - this.lo);
    g.font = "11px sans-serif";
    g.fillStyle = "#222";
    g.fillText(this.title, left, 12);
    g.strokeStyle = "#999";
    g.lineWidth = 1;
    g.strokeRect(left, top, w - left - right, h - top - bottom);
    g.fillStyle = "#555";
    g.strokeStyle = "#e4e4e4";
    for (const v of this.ticks) {
      g.beginPath(); g.moveTo(left + 1, y(v)); g.lineTo(w - right - 1, y(v)); g.stroke();
      const text = v.toFixed(this.decimals);
      g.fillText(text, left - 4 - g.measureText(text).width, y(v) + 4);
    }
    g.fillText(`${this.tEnd.toFixed(2)} s`, w - right - 44, h - 5);
    g.fillText("0", left, h - 5);
    g.setLineDash([4, 3]);
    g.strokeStyle = "#444";
    for (const v of this.limits) { g.beginPath(); g.moveTo(left, y(v)); g.lineTo(w - right, y(v)); g.stroke(); }
    g.setLineDash([]);
    let legend = left + g.measureText(this.title).width + 16; // the legend follows the title, above the box
    for (const s of this.series) {
      g.strokeStyle = s.colour;
      g.lineWidth = s.width || 1.4;
      g.globalAlpha = s.alpha === undefined ? 1 : s.alpha;
      g.lineCap = "butt";
      g.setLineDash(s.dashed ? [5, 3] : []);
      g.beginPath();
      s.values.forEach((v, i) => { const px = x(s.t ? s.t[i] : this.t[i]); if (i) g.lineTo(px, y(v)); else g.moveTo(px, y(v)); });
      g.stroke();
      g.setLineDash([]);
      g.globalAlpha = 1;
      g.fillStyle = s.colour;
      g.fillText(s.name, legend, 12);
      legend += g.measureText(s.name).width + 12;
    }
    g.strokeStyle = "#000";
    g.lineWidth = 1;
    g.beginPath();
    g.moveTo(x(cursor), top);
    g.lineTo(x(cursor), h - bottom);
    g.stroke();
  }
}

// Round tick values in [lo, hi]: the coarsest step of 1, 2 or 5 times a power of ten that puts at least
// three ticks there; and the decimals their labels need.
function roundTicks(lo, hi) {
  let step = Math.pow(10, Math.ceil(Math.log10(hi - lo)));
  const count = (s) => Math.floor(hi / s + 1e-9) - Math.ceil(lo / s - 1e-9) + 1;
  for (let k = 0; k < 40 && count(step) < 3; k++) {
    const m = Math.round(step / Math.pow(10, Math.floor(Math.log10(step) + 1e-9)));
    step *= m === 2 ? 0.5 : m === 5 ? 0.4 : 0.5; // 1 -> 0.5 -> 0.2 -> 0.1 of the power of ten
  }
  const ticks = [];
  const first = Math.ceil(lo / step - 1e-9), last = Math.floor(hi / step + 1e-9);
  for (let i = first; i <= last; i++) ticks.push(i * step + 0); // + 0: never -0
  return [ticks, Math.max(0, -Math.floor(Math.log10(step) + 1e-9))];
}

const DEG = 180 / Math.PI;
const column = (rows, j, scale = 1) => rows.map((r) => r[j] * scale);

function buildPlots(host, plans, tEnd) {
  const plots = [];
  if (plans.length === 1) {
    const p = plans[0];
    const j = p.theta[0].length;
    const names = p.joint_names;
    const joints = [...Array(j).keys()].map((i) => ({ name: names[i], values: column(p.theta, i, DEG), colour: SERIES[i % 10] }));
    const pos = [];
    for (const lim of p.position_limits) if (lim) pos.push(lim[0] * DEG, lim[1] * DEG);
    plots.push(new Plot(host, "joint angles (deg)", p.t, joints, { limits: pos, tEnd }));
    const rates = [...Array(j).keys()].map((i) => ({ name: names[i], values: column(p.dtheta, i), colour: SERIES[i % 10] }));
    const vel = [];
    for (const v of p.velocity_limits) if (v !== null) vel.push(-v, v);
    plots.push(new Plot(host, "joint rates (rad/s), limits dashed", p.t, rates, { limits: [...new Set(vel)], tEnd }));
    const euler = ["phi (x)", "rho (y)", "psi (z)"].map((name, i) => ({ name, values: column(p.euler, i), colour: SERIES[i] }));
    plots.push(new Plot(host, "attitude: Euler XYZ (deg)", p.t, euler, { tEnd }));
    plots.push(new Plot(host, "attitude error to the target (deg)", p.t, [{ name: "error", values: p.error, colour: "#000" }], { tEnd }));
  } else {
    // a curve that a later one would hide is wide, with a note, the one on top dashed (page.py's curve)
    const errs = plans.map((p, i) => ({ name: p.curve.label, values: p.error, t: p.t, colour: SERIES[i % 10],
                                         dashed: p.curve.dashed, width: p.curve.width, alpha: p.curve.alpha }));
    plots.push(new Plot(host, "attitude error to the target (deg), every method", plans[0].t, errs, { tEnd }));
  }
  return plots;
}

function main() {
  const status = document.getElementById("status");
  if (!hasWebGL()) {
    status.textContent = "This browser has no WebGL: the 3D view is off; the curves and the summary below still work.";
  }
  const plans = data.plans;
  const tEnd = Math.max(...plans.map((p) => p.duration));
  const views = [];
  if (hasWebGL()) {
    plans.forEach((plan, i) => views.push(new PlanView(plan, document.getElementById(`view-${i}`))));
  }
  const plots = buildPlots(document.getElementById("plots"), plans, tEnd);
  const slider = document.getElementById("time");
  const clock = document.getElementById("clock");
  const playButton = document.getElementById("play");
  const speed = document.getElementById("speed");
  slider.max = String(tEnd);
  slider.step = String(tEnd / 1000);
  let t = 0, playing = false, lastStamp = null;

  function show(time) {
    t = Math.max(0, Math.min(tEnd, time));
    const frames = views.map((v) => v.show(t));
    plans.forEach((p, i) => {
      const label = document.getElementById(`readout-${i}`);
      if (label) {
        const k = views.length ? frames[i] : 0;
        label.textContent = `t = ${Math.min(t, p.duration).toFixed(2)} s, attitude error ${p.error[k].toFixed(2)} deg`;
      }
    });
    for (const plot of plots) plot.draw(t);
    clock.textContent = `${t.toFixed(3)} s / ${tEnd.toFixed(3)} s`;
    slider.value = String(t);
    document.body.dataset.shownTime = t.toFixed(6);
  }

  function tick(stamp) {
    if (playing) {
      if (lastStamp !== null) {
        let next = t + (stamp - lastStamp) / 1000 * parseFloat(speed.value);
        if (next > tEnd) next = 0; // loop
        show(next);
      }
      lastStamp = stamp;
      requestAnimationFrame(tick);
    }
  }

  function setPlaying(on) {
    playing = on;
    playButton.textContent = on ? "pause" : "play";
    lastStamp = null;
    if (on) requestAnimationFrame(tick);
  }

  playButton.addEventListener("click", () => setPlaying(!playing));
  slider.addEventListener("input", () => { setPlaying(false); show(parseFloat(slider.value)); });
  for (const name of ["top", "side", "iso"]) {
    document.getElementById(`view-${name}`).addEventListener("click", () => { views.forEach((v) => v.setView(name)); show(t); });
  }
  window.addEventListener("resize", () => { views.forEach((v) => v.resize()); show(t); });
  const start = /(?:^#|&)t=([0-9.eE+-]+)/.exec(window.location.hash); // a link may open at a time: page.html#t=1.5
  show(start ? parseFloat(start[1]) || 0 : 0);
  document.body.dataset.height = String(Math.ceil(document.documentElement.scrollHeight)); // for a whole-page shot
  document.body.dataset.ready = "1";
}

main();
