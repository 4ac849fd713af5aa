// The viscover run viewer: the scene, the voxels coloured by coverage, the robots' paths and
// views, replayed step by step. Data: the page's JSON (viscover_ros/view/page.py) and one
// ArrayBuffer of packed arrays it describes. Rendering happens on demand (a change of the
// camera, the step or a layer), never in a busy loop.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

// figures.py's robot colours (matplotlib's tab10 order: red, green, blue, orange, ...)
const ROBOT_COLOURS = ['#d62728', '#2ca02c', '#1f77b4', '#ff7f0e', '#9467bd', '#8c564b',
  '#e377c2', '#bcbd22', '#17becf', '#7f7f7f'];
const RUN_COLOURS = ['#1f77b4', '#d62728'];
const VIEW_LENGTH = 1.5; // [m] depth of the small frustum drawn at each past view
const PATH_WIDTH = 0.35; // [m] width of the drawn trajectories
const VOXEL_FILL = 0.92; // drawn box edge / voxel edge (a gap shows the grid)
const MAX_CUBES = 100000; // voxels drawn as cubes at most (more: as square sprites)
const REPLAY_SECONDS = 20; // a full replay at speed 1
const DISTANCE_POSITIONS = 1000; // slider positions when two runs share a distance axis
const FREE = 0, OCCUPIED = 100; // OccupancyGrid cell values
const RADIO_COLOUR = '#ffd400'; // the lines between robots in radio contact
const RADIO_HEIGHT = 2.2; // [m] above the ground, over the robots' cones
const TYPED = { u1: Uint8Array, u2: Uint16Array, u4: Uint32Array, i1: Int8Array, f4: Float32Array };

function view(buffer, d) { // a packed array (page.py's Blob), un-shuffled if it was shuffled
  const T = TYPED[d.t];
  if (!d.s || T.BYTES_PER_ELEMENT === 1) return new T(buffer, d.o, d.n);
  const w = T.BYTES_PER_ELEMENT, n = d.n, src = new Uint8Array(buffer, d.o, n * w);
  const out = new Uint8Array(n * w);
  for (let b = 0; b < w; b++) { const base = b * n; for (let i = 0; i < n; i++) out[i * w + b] = src[base + i]; }
  return new T(out.buffer);
}

function undelta(delta, starts) { // page.py's group_deltas, inverted: starts(i) begins a run
  const out = new Uint32Array(delta.length);
  for (let i = 0; i < delta.length; i++) out[i] = starts(i) ? delta[i] : out[i - 1] + delta[i];
  return out;
}

function decodeTimeline(buffer, arrays) { // page.py's pack_timeline (and more), as typed arrays
  const A = {};
  for (const [k, d] of Object.entries(arrays)) A[k] = view(buffer, d);
  A.voxel = undelta(A.voxel_delta, i => i === 0 || A.first[i] !== A.first[i - 1]);
  const starts = new Uint8Array(A.change_slot_delta.length);
  for (let f = 0; f + 1 < A.change_offsets.length; f++) {
    if (A.change_offsets[f] < starts.length) starts[A.change_offsets[f]] = 1;
  }
  A.change_slot = undelta(A.change_slot_delta, i => starts[i] === 1);
  return A;
}

function upperBound(arr, x) { // first index whose value is > x (arr ascending)
  let lo = 0, hi = arr.length;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (arr[mid] <= x) lo = mid + 1; else hi = mid; }
  return lo;
}

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v; else if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function fmt(v) {
  if (v === null || v === undefined) return '\u2014';
  if (typeof v === 'boolean') return v ? 'yes' : 'no';
  if (typeof v === 'number') {
    if (Number.isInteger(v)) return v.toLocaleString('en-US');
    const a = Math.abs(v);
    return a >= 1000 ? v.toFixed(1) : a >= 1 ? v.toFixed(3) : v.toPrecision(4);
  }
  if (typeof v === 'string') return v;
  const s = JSON.stringify(v);
  return s.length > 90 ? s.slice(0, 87) + '\u2026' : s;
}

function srgbToLinear(c) { return c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4); }

// ------------------------------------------------------------------ one map's voxels

class VoxelMap {
  // The voxels of one timeline (page.py's pack_timeline): the team's map, or one robot's
  // (``own``: {robot, views}; its step k is the k-th view it held, at a.held_step[k - 1] of
  // the team's replay).
  constructor(timeline, a, own, rv) {
    this.t = timeline;
    this.a = a;
    this.own = own;
    this.lutLinear = rv.lutLinear;
    this.build(rv);
    this.psi = new Uint8Array(a.first_psi); // the quantised psi the viewer shows
    this.frame = 0; // frames applied so far
    this.step = -1;
    this.count = 0;
  }

  build(rv) {
    // up to MAX_CUBES voxels as lit instanced cubes; more as square sprites of the voxel's size
    // (one vertex each instead of 24: at the distance where that many voxels fit on the
    // screen, a cube and a square of the same size and colour look alike)
    const t = this.t, ids = this.a.voxel, n = ids.length;
    const [, ny, nz] = t.dims, size = t.size;
    const centre = new Float32Array(Math.max(n, 1) * 3);
    for (let i = 0; i < n; i++) {
      const id = ids[i], iz = id % nz, rest = (id - iz) / nz, iy = rest % ny, ix = (rest - iy) / ny;
      centre[3 * i] = t.origin[0] + (ix + 0.5) * size;
      centre[3 * i + 1] = t.origin[1] + (iy + 0.5) * size;
      centre[3 * i + 2] = t.origin[2] + (iz + 0.5) * size;
    }
    this.colours = new Float32Array(Math.max(n, 1) * 3);
    let obj;
    if (n <= MAX_CUBES) {
      const edge = size * VOXEL_FILL;
      obj = new THREE.InstancedMesh(new THREE.BoxGeometry(edge, edge, edge),
        new THREE.MeshLambertMaterial(), Math.max(n, 1));
      const m = new THREE.Matrix4();
      for (let i = 0; i < n; i++) {
        m.makeTranslation(centre[3 * i], centre[3 * i + 1], centre[3 * i + 2]);
        obj.setMatrixAt(i, m);
      }
      obj.instanceMatrix.needsUpdate = true;
      obj.instanceColor = new THREE.InstancedBufferAttribute(this.colours, 3);
      this.colourAttr = obj.instanceColor;
      this.showVoxels = k => { obj.count = k; };
    } else {
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(centre, 3));
      this.colourAttr = new THREE.BufferAttribute(this.colours, 3);
      g.setAttribute('color', this.colourAttr);
      // three.js scales sizes by (canvas height / 2) / depth: size / tan(fov / 2) is the
      // voxel's true projected size
      obj = new THREE.Points(g, new THREE.PointsMaterial({ vertexColors: true,
        size: size * VOXEL_FILL / Math.tan(rv.camera.fov * Math.PI / 360), sizeAttenuation: true }));
      this.showVoxels = k => { g.setDrawRange(0, k); };
    }
    this.showVoxels(0);
    obj.frustumCulled = false;
    rv.scene.add(obj);
    this.object = obj;
  }

  ownStep(step) { // the step of this map at the team's replay step ``step``
    return this.own ? upperBound(this.a.held_step, step) : step;
  }

  setStep(step) { // the map at the team's replay step ``step``
    const k = this.ownStep(step);
    this.applyFrames(k);
    this.step = k;
    this.count = upperBound(this.a.first, k);
    this.showVoxels(this.count);
  }

  colourSlot(i) {
    const c = this.colours, q = this.psi[i] * 3;
    c[3 * i] = this.lutLinear[q]; c[3 * i + 1] = this.lutLinear[q + 1]; c[3 * i + 2] = this.lutLinear[q + 2];
  }

  applyFrames(step) {
    // frames that ended by ``step``; going back replays from the start (cheap: typed arrays)
    const ends = this.a.frame_end, off = this.a.change_offsets, slot = this.a.change_slot,
      val = this.a.change_psi;
    const target = upperBound(ends, step);
    if (target < this.frame) {
      this.psi.set(this.a.first_psi);
      this.frame = 0;
      for (let i = 0; i < this.psi.length; i++) this.colourSlot(i);
    } else if (this.frame === 0 && this.step < 0) {
      for (let i = 0; i < this.psi.length; i++) this.colourSlot(i);
    }
    for (let f = this.frame; f < target; f++) {
      for (let j = off[f]; j < off[f + 1]; j++) { this.psi[slot[j]] = val[j]; this.colourSlot(slot[j]); }
    }
    this.frame = target;
    this.colourAttr.needsUpdate = true;
  }
}

// ------------------------------------------------------------------------------- one run

class RunView {
  constructor(run, buffer, lut, container, index) {
    this.run = run;
    this.index = index;
    const A = decodeTimeline(buffer, run.arrays);
    this.a = A;
    this.buffer = buffer;
    this.steps = run.timeline.steps;
    this.lutLinear = new Float32Array(256 * 3);
    for (let i = 0; i < 256 * 3; i++) this.lutLinear[i] = srgbToLinear(lut[i] / 255);
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(0x20252b);
    container.append(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.1, 5000);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.screenSpacePanning = true;
    this.scene.add(new THREE.AmbientLight(0xffffff, 1.9));
    const sun = new THREE.DirectionalLight(0xffffff, 1.4);
    sun.position.set(0.4, -0.7, 1.0);
    this.scene.add(sun);
    this.layers = {};
    this.buildPoints();
    this.buildMap();
    this.buildVoxels();
    this.buildViews();
    this.buildTrajectories();
    this.buildRobots();
    this.buildRadio();
    this.home();
    this.step = -1;
  }

  buildPoints() {
    const s = this.run.scene, q = this.a.points, n = q.length / 3;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(q, 3, true));
    const colour = new Float32Array(n * 3);
    for (let i = 0; i < n; i++) {
      const c = srgbToLinear(0.42 + 0.45 * q[3 * i + 2] / 65535);
      colour[3 * i] = colour[3 * i + 1] = colour[3 * i + 2] = c;
    }
    g.setAttribute('color', new THREE.BufferAttribute(colour, 3));
    const pts = new THREE.Points(g, new THREE.PointsMaterial({ size: 2, sizeAttenuation: false,
      vertexColors: true }));
    pts.scale.set(...s.points_span);
    pts.position.set(...s.points_lo);
    pts.frustumCulled = false;
    this.scene.add(pts);
    this.layers.points = [pts];
  }

  buildMap() {
    const o = this.run.scene.occupancy, [nx, ny] = o.shape, cells = this.a.occupancy;
    const data = new Uint8Array(nx * ny * 4);
    for (let ix = 0; ix < nx; ix++) {
      for (let iy = 0; iy < ny; iy++) {
        const v = cells[ix * ny + iy], p = (iy * nx + ix) * 4;
        const grey = v === FREE ? 232 : v === OCCUPIED ? 92 : 0;
        data[p] = data[p + 1] = data[p + 2] = grey;
        data[p + 3] = v === FREE || v === OCCUPIED ? 255 : 0;
      }
    }
    const tex = new THREE.DataTexture(data, nx, ny, THREE.RGBAFormat);
    tex.magFilter = THREE.NearestFilter;
    tex.colorSpace = THREE.SRGBColorSpace;
    tex.needsUpdate = true;
    const w = nx * o.resolution, h = ny * o.resolution;
    const plane = new THREE.Mesh(new THREE.PlaneGeometry(w, h),
      new THREE.MeshBasicMaterial({ map: tex, transparent: true, opacity: 0.85,
        depthWrite: false }));
    plane.position.set(o.origin[0] + w / 2, o.origin[1] + h / 2, -0.02);
    this.scene.add(plane);
    this.layers.map = [plane];
  }

  buildVoxels() {
    // maps[0] is the team's map; maps[1 + i] robot i's own (a decentralised run), built when
    // first shown
    this.maps = [new VoxelMap(this.run.timeline, this.a, null, this)];
    for (const m of this.run.team ? this.run.team.maps : []) {
      this.maps.push({ robot: m.robot, views: m.views, timeline: m.timeline, arrays: m.arrays });
    }
    this.mapIndex = 0;
    this.map = this.maps[0];
    this.layers.voxels = [this.map.object];
  }

  selectMap(index) { // 0: the team's map, 1 + i: robot i's; returns whether there is such a map
    if (!(index >= 0 && index < this.maps.length)) return false;
    let m = this.maps[index];
    if (!(m instanceof VoxelMap)) {
      const a = decodeTimeline(this.buffer, m.arrays);
      m = this.maps[index] = new VoxelMap(m.timeline, a, { robot: m.robot, views: m.views }, this);
    }
    this.map.object.visible = false;
    this.map = m;
    this.mapIndex = index;
    this.layers.voxels = [m.object];
    m.object.visible = this.layerOn('voxels');
    this.setStep(this.step, true);
    return true;
  }

  get psi() { return this.map.psi; }

  get voxelCount() { return this.map.count; }

  buildViews() {
    const cam = this.run.camera, pose = this.a.obs_pose, robot = this.a.obs_robot;
    const k = pose.length / 3, half = Math.tan((cam.fov_deg * Math.PI / 180) / 2);
    const pos = new Float32Array(k * 16 * 3), col = new Float32Array(k * 16 * 3);
    const w = VIEW_LENGTH * half;
    const colour = new THREE.Color();
    for (let i = 0; i < k; i++) {
      const x = pose[3 * i], y = pose[3 * i + 1], yaw = pose[3 * i + 2];
      const dx = Math.cos(yaw), dy = Math.sin(yaw), h = cam.height;
      const c = [x, y, h];
      const corners = [[1, 1], [1, -1], [-1, -1], [-1, 1]].map(([a, b]) => [
        x + VIEW_LENGTH * dx + a * w * dy, y + VIEW_LENGTH * dy - a * w * dx, h + b * w]);
      const seg = [];
      for (let j = 0; j < 4; j++) seg.push(c, corners[j], corners[j], corners[(j + 1) % 4]);
      colour.set(ROBOT_COLOURS[robot[i] % ROBOT_COLOURS.length]);
      seg.forEach((p, j) => { pos.set(p, (i * 16 + j) * 3); col.set([colour.r, colour.g, colour.b], (i * 16 + j) * 3); });
    }
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    g.setAttribute('color', new THREE.BufferAttribute(col, 3));
    this.frusta = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ vertexColors: true,
      transparent: true, opacity: 0.75 }));
    this.frusta.frustumCulled = false;
    this.scene.add(this.frusta);
    // the view of the current step, drawn to its full depth (delta_min .. delta_max)
    const ring = 48, cone = new Float32Array((2 * ring + 8) * 2 * 3);
    const cg = new THREE.BufferGeometry();
    cg.setAttribute('position', new THREE.BufferAttribute(cone, 3));
    this.current = new THREE.LineSegments(cg, new THREE.LineBasicMaterial({ color: 0xffffff,
      depthTest: false, transparent: true }));
    this.current.renderOrder = 3; // the view of this step is never hidden
    this.current.frustumCulled = false;
    this.current.visible = false;
    this.scene.add(this.current);
    this.layers.views = [this.frusta];
    this.layers.current = [this.current];
  }

  drawCurrent(i) {
    const cam = this.run.camera, pose = this.a.obs_pose, ring = 48;
    const x = pose[3 * i], y = pose[3 * i + 1], yaw = pose[3 * i + 2], h = cam.height;
    const half = Math.tan((cam.fov_deg * Math.PI / 180) / 2), dx = Math.cos(yaw), dy = Math.sin(yaw);
    const at = (dist, ang) => {
      const r = dist * half;
      return [x + dist * dx + r * Math.cos(ang) * dy, y + dist * dy - r * Math.cos(ang) * dx,
        h + r * Math.sin(ang)];
    };
    const out = [];
    for (const d of [Math.max(cam.delta_min, 0.05), cam.delta_max]) {
      for (let j = 0; j < ring; j++) out.push(at(d, 2 * Math.PI * j / ring), at(d, 2 * Math.PI * (j + 1) / ring));
    }
    for (let j = 0; j < 8; j++) {
      const ang = 2 * Math.PI * j / 8;
      out.push([x, y, h], at(cam.delta_max, ang));
    }
    const arr = this.current.geometry.attributes.position.array;
    out.forEach((p, j) => arr.set(p, 3 * j));
    this.current.geometry.attributes.position.needsUpdate = true;
    this.current.material.color.set(ROBOT_COLOURS[this.a.obs_robot[i] % ROBOT_COLOURS.length]);
    this.current.visible = this.layerOn('current');
  }

  buildTrajectories() {
    // each path a flat ribbon PATH_WIDTH wide on the ground (WebGL draws lines 1 px wide),
    // drawn over everything: a path hidden under the voxels it explains would be lost
    this.paths = [];
    for (const t of this.run.trajectories) {
      const xy = view(window.VISCOVER_BLOB, t.xy), n = xy.length / 2;
      const pos = new Float32Array(Math.max(n - 1, 1) * 6 * 3);
      const h = PATH_WIDTH / 2;
      for (let i = 0; i + 1 < n; i++) {
        const x0 = xy[2 * i], y0 = xy[2 * i + 1], x1 = xy[2 * i + 2], y1 = xy[2 * i + 3];
        const len = Math.hypot(x1 - x0, y1 - y0) || 1, nx = -(y1 - y0) / len * h, ny = (x1 - x0) / len * h;
        const quad = [[x0 + nx, y0 + ny], [x0 - nx, y0 - ny], [x1 + nx, y1 + ny],
          [x1 + nx, y1 + ny], [x0 - nx, y0 - ny], [x1 - nx, y1 - ny]];
        quad.forEach(([x, y], j) => pos.set([x, y, 0.06], (6 * i + j) * 3));
      }
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
      const ribbon = new THREE.Mesh(g, new THREE.MeshBasicMaterial({
        color: ROBOT_COLOURS[t.robot % ROBOT_COLOURS.length], depthTest: false,
        transparent: true, opacity: 0.85, side: THREE.DoubleSide }));
      ribbon.renderOrder = 2;
      ribbon.frustumCulled = false;
      this.scene.add(ribbon);
      this.paths.push({ line: ribbon, step: view(window.VISCOVER_BLOB, t.step) });
    }
    this.layers.paths = this.paths.map(p => p.line);
  }

  buildRobots() {
    this.robots = [];
    const geo = new THREE.ConeGeometry(0.55, 1.6, 16);
    geo.rotateZ(-Math.PI / 2); // the cone's tip along +x: the robot's heading at yaw 0
    for (let r = 0; r < this.run.robots; r++) {
      const m = new THREE.Mesh(geo, new THREE.MeshLambertMaterial({
        color: ROBOT_COLOURS[r % ROBOT_COLOURS.length] }));
      m.visible = false;
      this.scene.add(m);
      this.robots.push(m);
    }
    this.layers.robots = this.robots;
  }

  buildRadio() {
    // a decentralised run: a line between every two robots in radio contact at this step
    // (page.py computed the pairs with the core's own reach test), and a dot where each robot
    // was when the radio was asked
    this.layers.radio = [];
    const team = this.run.team;
    if (!team) return;
    const R = this.run.robots, A = {};
    for (const [k, d] of Object.entries(team.arrays)) A[k] = view(this.buffer, d);
    this.radio = A;
    const lg = new THREE.BufferGeometry();
    lg.setAttribute('position', new THREE.BufferAttribute(new Float32Array(Math.max(1, R * (R - 1)) * 3), 3));
    this.contactLines = new THREE.LineSegments(lg, new THREE.LineBasicMaterial({
      color: RADIO_COLOUR, depthTest: false, transparent: true, linewidth: 2 }));
    const dg = new THREE.BufferGeometry();
    dg.setAttribute('position', new THREE.BufferAttribute(new Float32Array(R * 3), 3));
    this.radioDots = new THREE.Points(dg, new THREE.PointsMaterial({ color: RADIO_COLOUR,
      size: 7, sizeAttenuation: false, depthTest: false }));
    for (const o of [this.contactLines, this.radioDots]) {
      o.renderOrder = 4; o.frustumCulled = false; this.scene.add(o);
    }
    this.layers.radio = [this.contactLines, this.radioDots];
    this.contacts = [];
  }

  contactsAt(step) { // [[a, b], ...] the pairs in radio contact at ``step``
    if (!this.radio) return [];
    const R = this.run.robots, off = this.radio.contact_offsets, pair = this.radio.contact_pair;
    const out = [];
    for (let j = off[step]; j < off[step + 1]; j++) out.push([Math.floor(pair[j] / R), pair[j] % R]);
    return out;
  }

  drawRadio(step) {
    if (!this.radio) return;
    const R = this.run.robots, xy = this.radio.radio_xy, placed = this.radio.radio_placed;
    const at = r => [xy[(step * R + r) * 2], xy[(step * R + r) * 2 + 1], RADIO_HEIGHT];
    this.contacts = this.contactsAt(step);
    const lines = this.contactLines.geometry.attributes.position;
    this.contacts.forEach(([a, b], j) => { lines.array.set(at(a), 6 * j); lines.array.set(at(b), 6 * j + 3); });
    lines.needsUpdate = true;
    this.contactLines.geometry.setDrawRange(0, 2 * this.contacts.length);
    const dots = this.radioDots.geometry.attributes.position;
    let n = 0;
    for (let r = 0; r < R; r++) if (placed[step * R + r]) dots.array.set(at(r), 3 * n++);
    dots.needsUpdate = true;
    this.radioDots.geometry.setDrawRange(0, n);
  }

  home(top = false) {
    const s = this.run.scene, lo = s.points_lo, span = s.points_span;
    const cx = lo[0] + span[0] / 2, cy = lo[1] + span[1] / 2;
    // farther away in a narrow view (two runs side by side), so the whole scene fits
    const ext = Math.max(span[0], span[1], 10) * Math.max(1, 1.1 / this.camera.aspect);
    this.controls.target.set(cx, cy, 0);
    if (top) this.camera.position.set(cx, cy - 0.001 * ext, 1.25 * ext); // a map, north up
    else this.camera.position.set(cx - 0.4 * ext, cy - 0.95 * ext, 0.75 * ext);
    this.camera.far = 20 * ext;
    this.camera.updateProjectionMatrix();
    this.controls.update();
  }

  layerOn(name) { return this.visibleLayers ? this.visibleLayers[name] !== false : true; }

  setLayers(on) {
    this.visibleLayers = on;
    for (const [name, objs] of Object.entries(this.layers)) {
      for (const o of objs) {
        if (name === 'robots' || name === 'current') continue;
        o.visible = on[name] !== false;
      }
    }
    this.setStep(this.step, true);
  }

  setStep(step, force = false) {
    step = Math.max(0, Math.min(this.steps, step | 0));
    if (step === this.step && !force) return;
    this.map.setStep(step);
    this.frusta.geometry.setDrawRange(0, step * 16);
    for (const p of this.paths) p.line.geometry.setDrawRange(0, 6 * Math.max(0, upperBound(p.step, step) - 1));
    const last = new Array(this.run.robots).fill(-1);
    for (let i = 0; i < step; i++) last[this.a.obs_robot[i]] = i;
    const pose = this.a.obs_pose;
    this.robots.forEach((m, r) => {
      const i = last[r];
      m.visible = i >= 0 && this.layerOn('robots');
      if (i >= 0) { m.position.set(pose[3 * i], pose[3 * i + 1], 0.8); m.rotation.set(0, 0, pose[3 * i + 2]); }
    });
    if (step > 0) this.drawCurrent(step - 1); else this.current.visible = false;
    this.drawRadio(step);
    this.step = step;
  }

  stepAtDistance(d) { return Math.max(0, upperBound(this.a.team_distance, d) - 1); }

  resize() {
    const w = this.container.clientWidth, h = this.container.clientHeight;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  render() { this.renderer.render(this.scene, this.camera); }

  describe(step) {
    const a = this.a, r = this.run;
    let text = `step ${step} of ${this.steps}`;
    if (step > 0) text += ` \u00b7 robot ${a.obs_robot[step - 1]} view ${a.obs_step[step - 1]}`;
    text += ` \u00b7 ${a.team_distance[step].toFixed(1)} m \u00b7 ${fmt(a.observed[step])} voxels observed` +
      ` (${fmt(a.full[step])} full)`;
    const mc = a.mean_coverage[step];
    if (Number.isFinite(mc)) text += ` \u00b7 mean coverage ${mc.toFixed(4)}`;
    const m = this.map;
    if (m.own) {
      text += ` \u00b7 robot ${m.own.robot}'s map: ${m.step} of its ${m.own.views} views held, ` +
        `${fmt(m.a.observed[m.step])} voxels observed (${fmt(m.a.full[m.step])} full)`;
    }
    if (this.radio) {
      text += ' \u00b7 in radio contact: ' + (this.contacts.length
        ? this.contacts.map(([x, y]) => `${x}\u2013${y}`).join(', ') : 'none');
    }
    return text;
  }
}

// ----------------------------------------------------------------------------- the page

function colourBar(lut, limCov) {
  const c = el('canvas', { width: 256, height: 1 });
  const ctx = c.getContext('2d'), img = ctx.createImageData(256, 1);
  for (let i = 0; i < 256; i++) {
    img.data.set([lut[3 * i], lut[3 * i + 1], lut[3 * i + 2], 255], 4 * i);
  }
  ctx.putImageData(img, 0, 0);
  return el('div', { class: 'colourbar' }, c,
    el('div', { class: 'ticks' }, ...['0', '0.25', `${limCov} covered`, '0.75', '1'].map(t => el('span', { text: t }))),
    el('div', { class: 'caption', text: 'coverage \u03c8 of each voxel: the mean depth of its ' +
      'points along the rays that saw them (eq. 8-9); LimCov = ' + limCov + ' is full coverage, ' +
      'low values were seen only from one side' }));
}

function niceTicks(max, n = 5) {
  if (!(max > 0)) return [0];
  const raw = max / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map(m => m * mag).find(s => s >= raw);
  const out = [];
  for (let v = 0; v <= max + 1e-9; v += step) out.push(v);
  return out;
}

class Chart {
  constructor(views, onSeek) {
    this.views = views;
    this.canvas = el('canvas');
    this.canvas.addEventListener('click', e => {
      const r = this.canvas.getBoundingClientRect();
      const d = this.x0 + (e.clientX - r.left - this.pad.l) / this.sx;
      onSeek(Math.max(0, d));
    });
    this.pad = { l: 52, r: 8, t: 8, b: 30 };
  }

  draw(current) {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth || 340, h = c.clientHeight || 190;
    c.width = w * dpr; c.height = h * dpr;
    const ctx = c.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const p = this.pad;
    let maxD = 1, maxV = 1;
    for (const v of this.views) {
      const a = v.a;
      maxD = Math.max(maxD, a.team_distance[a.team_distance.length - 1]);
      maxV = Math.max(maxV, a.observed[a.observed.length - 1]);
    }
    this.x0 = 0; this.sx = (w - p.l - p.r) / maxD;
    const sy = (h - p.t - p.b) / maxV, X = d => p.l + d * this.sx, Y = n => h - p.b - n * sy;
    ctx.font = '11px system-ui, sans-serif'; ctx.fillStyle = '#5d6670'; ctx.strokeStyle = '#e3e6e9';
    ctx.lineWidth = 1;
    for (const t of niceTicks(maxV, 4)) {
      ctx.beginPath(); ctx.moveTo(p.l, Y(t)); ctx.lineTo(w - p.r, Y(t)); ctx.stroke();
      ctx.textAlign = 'right'; ctx.fillText(t >= 1000 ? `${t / 1000}k` : `${t}`, p.l - 4, Y(t) + 4);
    }
    for (const t of niceTicks(maxD, 5)) {
      ctx.textAlign = 'center'; ctx.fillText(`${t}`, X(t), h - p.b + 14);
    }
    ctx.fillText('team distance [m]', p.l + (w - p.l - p.r) / 2, h - 3);
    this.views.forEach((v, k) => {
      const a = v.a, colour = RUN_COLOURS[k % RUN_COLOURS.length];
      for (const [series, dash] of [[a.observed, []], [a.full, [4, 3]]]) {
        ctx.beginPath(); ctx.setLineDash(dash); ctx.strokeStyle = colour; ctx.lineWidth = 1.6;
        for (let i = 0; i < series.length; i++) {
          const x = X(a.team_distance[i]), y = Y(series[i]);
          if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
        }
        ctx.stroke();
      }
      ctx.setLineDash([]);
      const s = v.step < 0 ? 0 : v.step;
      ctx.fillStyle = colour;
      ctx.beginPath(); ctx.arc(X(a.team_distance[s]), Y(a.observed[s]), 3.5, 0, 2 * Math.PI); ctx.fill();
    });
    if (current !== null) {
      ctx.strokeStyle = '#1d2227'; ctx.setLineDash([2, 2]); ctx.lineWidth = 1;
      ctx.beginPath(); ctx.moveTo(X(current), p.t); ctx.lineTo(X(current), h - p.b); ctx.stroke();
      ctx.setLineDash([]);
    }
  }
}

function metricsTable(runs) {
  const first = ['voxels_observed', 'voxels_full', 'voxels_empty', 'voxels_per_metre',
    'full_voxels_per_metre', 'mean_coverage', 'coverage_deviation', 'distance_m', 'observations',
    'moves', 'rotations', 'robots', 'strategy', 'seed', 'engine', 'robots_lost'];
  const keys = [];
  for (const k of first) if (runs.some(r => k in r.metrics)) keys.push(k);
  for (const r of runs) for (const k of Object.keys(r.metrics)) if (!keys.includes(k)) keys.push(k);
  const head = el('tr', {}, el('th', { text: 'metric' }),
    ...runs.map((r, i) => el('th', { text: runs.length > 1 ? 'ABCD'[i] : 'value' })));
  const rows = keys.map(k => el('tr', {}, el('th', { text: k }),
    ...runs.map(r => el('td', { class: typeof r.metrics[k] === 'number' ? 'num' : '', text: fmt(r.metrics[k]) }))));
  return el('div', { class: 'scroll' }, el('table', { class: 'metrics' }, head, ...rows));
}

function robotTable(run) {
  const keys = ['robot'];
  for (const r of run.per_robot) for (const k of Object.keys(r)) if (!keys.includes(k)) keys.push(k);
  const head = el('tr', {}, ...keys.map(k => el('th', { text: k })));
  const rows = run.per_robot.map(r => el('tr', {}, ...keys.map(k => {
    const td = el('td', { class: typeof r[k] === 'number' ? 'num' : '', text: fmt(r[k]) });
    if (k === 'robot') {
      td.prepend(el('i', { style: `display:inline-block;width:9px;height:9px;margin-right:4px;` +
        `background:${ROBOT_COLOURS[r.robot % ROBOT_COLOURS.length]}` }));
    }
    return td;
  })));
  return el('div', { class: 'scroll' }, el('table', { class: 'per-robot' }, head, ...rows));
}

function paramsTable(run) {
  const rows = Object.keys(run.params).sort().map(k => el('tr', {}, el('th', { text: k }),
    el('td', { text: fmt(run.params[k]) })));
  return el('details', {}, el('summary', { text: 'every parameter of the run' }),
    el('table', {}, ...rows));
}

function teamControls(views, teams, robots, render) {
  // a decentralised run: which map colours the voxels (the team's, or one robot's own), and
  // the legend of the radio contact lines
  const select = el('select', { 'aria-label': 'map shown', id: 'map-select' },
    el('option', { value: 0, text: 'team (every view)' }));
  const most = Math.max(...teams.map(r => r.team.maps.length));
  for (let r = 0; r < Math.min(most, robots); r++) select.append(el('option', { value: r + 1, text: `robot ${r}` }));
  select.addEventListener('change', () => {
    for (const v of views) if (!v.selectMap(Number(select.value))) v.selectMap(0);
    for (const v of views) v.now.textContent = v.describe(v.step);
    render();
  });
  const out = [el('h2', { text: 'map' }), el('label', {}, 'voxels of ', select)];
  out.push(el('div', { class: 'caption', text: teams[0].team.maps.length
    ? "a robot's map: the views it held by this step (its own, and its peers' as they reached it)"
    : "each robot's map is not known for this run (see what is drawn)" }));
  const r = teams[0].team.radio;
  const bits = [`range ${fmt(r.range_m)} m`, r.blocking ? 'occupied cells block' : 'walls do not block'];
  out.push(el('h2', { text: 'radio' }), el('div', { class: 'legend radio' },
    el('i', { class: 'line', style: `background:${RADIO_COLOUR}` }),
    `two robots in radio contact at this step (the core's reach test: ${bits.join(', ')})`));
  return out;
}

function subtitle(run) {
  const m = run.metrics;
  const bits = [m.strategy, `${m.robots} robots`, `seed ${m.seed}`,
    run.kind === 'ros' ? 'ROS 2 graph (viscover launch)' : 'headless (viscover run)',
    `scene ${run.scene.folder}`];
  return bits.filter(Boolean).join(' \u00b7 ');
}

export function start(data, buffer) {
  window.VISCOVER_BLOB = buffer;
  const app = document.getElementById('app');
  app.textContent = '';
  const runs = data.runs, two = runs.length > 1;
  const header = el('header', {},
    el('h1', { text: `viscover \u00b7 ${runs.map(r => r.label).join('  vs  ')}` }),
    ...runs.map((r, i) => el('div', { class: 'sub', text: (two ? 'AB'[i] + ': ' : '') + subtitle(r) })));
  const viewsBox = el('section', { class: 'views' });
  const aside = el('aside');
  const slider = el('input', { type: 'range', min: 0, value: 0, step: 1, 'aria-label': 'replay position' });
  const play = el('button', { type: 'button', text: '\u25b6 play' });
  const speed = el('select', { 'aria-label': 'replay speed' },
    ...[0.5, 1, 2, 4].map(s => { const o = el('option', { value: s, text: `${s}\u00d7` }); if (s === 1) o.selected = true; return o; }));
  const label = el('span', { class: 'label' });
  const footer = el('footer', {}, play, slider, speed, label);
  app.append(header, el('main', { class: two ? 'two' : '' }, viewsBox, aside), footer);

  const views = runs.map((run, i) => {
    const box = el('div', { class: 'view' });
    viewsBox.append(box);
    const v = new RunView(run, buffer, data.lut, box, i);
    v.tag = el('div', { class: 'tag' });
    v.tag.append(el('b', { text: (two ? 'AB'[i] + ': ' : '') + run.label }),
      ` \u2014 ${fmt(run.metrics.voxels_observed)} voxels observed, ${fmt(run.metrics.voxels_per_metre)} per metre`);
    v.now = el('div', { class: 'now' });
    box.append(v.tag, v.now);
    return v;
  });
  const sameScene = two && runs[0].scene.id === runs[1].scene.id;
  let syncing = false, queued = false;
  function render() {
    if (queued) return;
    queued = true;
    requestAnimationFrame(() => { queued = false; views.forEach(v => v.render()); });
  }
  views.forEach(v => v.controls.addEventListener('change', () => {
    if (sameScene && !syncing) {
      syncing = true;
      for (const o of views) {
        if (o === v) continue;
        o.camera.position.copy(v.camera.position);
        o.controls.target.copy(v.controls.target);
        o.controls.update();
      }
      syncing = false;
    }
    render();
  }));
  new ResizeObserver(() => { views.forEach(v => v.resize()); render(); chart.draw(current()); })
    .observe(viewsBox);

  // the replay position: a step (one run) or a team distance shared by both runs
  const maxDistance = Math.max(...views.map(v => v.a.team_distance[v.a.team_distance.length - 1]), 1e-9);
  slider.max = two ? DISTANCE_POSITIONS : views[0].steps;
  const current = () => two ? slider.value / DISTANCE_POSITIONS * maxDistance
    : views[0].a.team_distance[views[0].step < 0 ? 0 : views[0].step];
  function seek(value) {
    slider.value = value;
    const v = Number(slider.value);
    for (const rv of views) rv.setStep(two ? rv.stepAtDistance(v / DISTANCE_POSITIONS * maxDistance) : v);
    for (const rv of views) rv.now.textContent = rv.describe(rv.step);
    label.textContent = two ? `team distance ${current().toFixed(1)} m of ${maxDistance.toFixed(1)} m`
      : `step ${views[0].step} of ${views[0].steps}`;
    chart.draw(two ? current() : null);
    render();
    window.viscover.value = v;
  }
  slider.addEventListener('input', () => seek(Number(slider.value)));

  // aside: colour bar, legend, layers, chart, tables
  aside.append(el('h2', { text: 'coverage' }), colourBar(data.lut, runs[0].lim_cov));
  const legend = el('div', { class: 'legend' });
  const robots = Math.max(...runs.map(r => r.robots));
  for (let r = 0; r < robots; r++) {
    const s = el('span'); s.append(el('i', { style: `background:${ROBOT_COLOURS[r % ROBOT_COLOURS.length]}` }), `robot ${r}`);
    legend.append(s);
  }
  aside.append(el('h2', { text: 'robots' }), legend);
  const teams = runs.filter(r => r.team);
  if (teams.length) aside.append(...teamControls(views, teams, robots, render));
  const layerNames = { points: 'scene points', voxels: 'voxels', map: 'occupancy map',
    paths: 'trajectories', views: 'views', current: 'current view', robots: 'robots' };
  if (teams.length) layerNames.radio = 'radio contact';
  const on = {};
  const layers = el('div', { class: 'layers' });
  for (const [k, text] of Object.entries(layerNames)) {
    on[k] = true;
    const box = el('input', { type: 'checkbox', 'data-layer': k });
    box.checked = true;
    box.addEventListener('change', () => { on[k] = box.checked; views.forEach(v => v.setLayers(on)); render(); });
    const l = el('label'); l.append(box, ' ' + text); layers.append(l);
  }
  const cameraButtons = el('div', { class: 'layers' });
  for (const [text, top] of [['oblique view', false], ['top view', true]]) {
    const b = el('button', { type: 'button', text });
    b.addEventListener('click', () => { views.forEach(v => v.home(top)); render(); });
    cameraButtons.append(b, ' ');
  }
  aside.append(el('h2', { text: 'layers' }), layers, cameraButtons);
  const chart = new Chart(views, d => {
    seek(two ? Math.round(d / maxDistance * DISTANCE_POSITIONS) : views[0].stepAtDistance(d));
  });
  aside.append(el('h2', { text: 'voxels observed (solid) and full (dashed)' +
    (two ? ': A blue, B red' : '') }),
    el('div', { class: 'chart' }, chart.canvas));
  aside.append(el('h2', { text: 'metrics.json' }), metricsTable(runs));
  runs.forEach((r, i) => {
    aside.append(el('h2', { text: (two ? 'AB'[i] + ': ' : '') + 'per robot' }), robotTable(r));
  });
  runs.forEach((r, i) => {
    const t = r.timeline, s = r.scene;
    const lines = [`${fmt(s.points_shown)} of ${fmt(s.points_total)} scene points drawn`,
      ...(r.team ? [`radio contact at ${r.team.position_source}`,
        `each robot's map: ${r.team.maps.length ? 'from peers.csv' : 'not known'}`] : []),
      `${fmt(t.voxels)} voxels ever full` + (t.level > 1 ? `, merged ${t.level}\u00b3 (${t.size} m)` : ''),
      `${t.steps} views replayed in ${t.frames} frames (${fmt(t.changes)} coverage changes)`,
      `trajectories: ${r.trajectory_source}`, ...r.notes];
    const box = el('div', { class: r.notes.length ? 'notes' : '' });
    lines.forEach(l => box.append(el('div', { text: l })));
    aside.append(el('h2', { text: (two ? 'AB'[i] + ': ' : '') + 'what is drawn' }), box, paramsTable(r));
  });

  // playing
  let playing = false, lastTime = 0, carry = 0;
  function tick(now) {
    if (!playing) return;
    const dt = Math.min(0.25, (now - lastTime) / 1000);
    lastTime = now;
    carry += dt * Number(slider.max) / REPLAY_SECONDS * Number(speed.value);
    const adv = Math.floor(carry);
    if (adv > 0) {
      carry -= adv;
      const next = Math.min(Number(slider.max), Number(slider.value) + adv);
      seek(next);
      if (next >= Number(slider.max)) { setPlaying(false); return; }
    }
    requestAnimationFrame(tick);
  }
  function setPlaying(p) {
    playing = p;
    play.textContent = p ? '\u275a\u275a pause' : '\u25b6 play';
    if (p) {
      if (Number(slider.value) >= Number(slider.max)) seek(0);
      lastTime = performance.now(); carry = 0; requestAnimationFrame(tick);
    }
  }
  play.addEventListener('click', () => setPlaying(!playing));
  document.addEventListener('keydown', e => {
    if ((e.target instanceof HTMLInputElement && e.target.type !== 'range')
      || e.target instanceof HTMLSelectElement || e.target instanceof HTMLButtonElement) return;
    if (e.key === ' ') { e.preventDefault(); setPlaying(!playing); }
    else if (e.key === 'ArrowRight') seek(Number(slider.value) + 1);
    else if (e.key === 'ArrowLeft') seek(Number(slider.value) - 1);
    else if (e.key === 'Home') seek(0);
    else if (e.key === 'End') seek(Number(slider.max));
  });

  window.viscover = Object.assign(window.viscover || {}, {
    ready: false, slider, views, seek, steps: views.map(v => v.steps),
    shown: () => views.map(v => ({ step: v.step, voxels: v.voxelCount })),
    contacts: () => views.map(v => v.contacts || []),
  });
  views.forEach(v => { v.resize(); v.home(); });
  seek(Number(slider.max)); // open at the end of the run: the whole coverage
  const times = window.viscoverTimes || {};
  times.built = performance.now();
  requestAnimationFrame(() => requestAnimationFrame(() => {
    times.drawn = performance.now();
    window.viscover.times = times;
    window.viscover.ready = true;
  }));
}
