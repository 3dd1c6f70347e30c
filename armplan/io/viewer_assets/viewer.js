// armplan viewer: the page code. Reads the scene from <script id="armplan-data"> (written by
// armplan.io.viewer), computes the forward kinematics of every chain from the joint angles in
// the page (the chain folded into constant 4x4 matrices, T = A_0 Rz(q_1) A_1 ... Rz(q_n) A_n,
// exactly as armplan.model.kinematics does) and draws it with three.js (global THREE).
// Lengths in m, angles in rad, the robot base frame: x forward, y left, z up.
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("armplan-data").textContent);

  // ---------------------------------------------------------------- data
  function decode(b64, Type) {
    const s = atob(b64);
    const u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return new Type(u.buffer);
  }
  const t = decode(D.motion.t, Float64Array);
  const F = t.length;
  const nm = D.motion.joints.length;              // moving joints
  const Q = decode(D.motion.q, Float32Array);      // (F, nm)
  const QD = decode(D.motion.qd, Float32Array);
  const TAU = D.motion.tau ? decode(D.motion.tau, Float32Array) : null;
  const R = D.robot;
  const moving = D.motion.joints.map((j) => R.joint_names.indexOf(j));
  const vel = moving.map((k) => R.limits.velocity[k]);
  const eff = moving.map((k) => R.limits.effort[k]);

  // ---------------------------------------------------------------- kinematics (row-major 4x4)
  function mul(a, b) {
    const o = new Float64Array(16);
    for (let r = 0; r < 4; r++)
      for (let c = 0; c < 4; c++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[4 * r + k] * b[4 * k + c];
        o[4 * r + c] = s;
      }
    return o;
  }
  function rotz(m, q) { // m * Rz(q)
    const c = Math.cos(q), s = Math.sin(q), o = Float64Array.from(m);
    for (let r = 0; r < 3; r++) {
      o[4 * r] = c * m[4 * r] + s * m[4 * r + 1];
      o[4 * r + 1] = c * m[4 * r + 1] - s * m[4 * r];
    }
    return o;
  }
  const chains = R.chains.map((c) => ({
    name: c.name, tool: c.tool, index: c.joint_index,
    A: c.A.map((a) => Float64Array.from(a)),
  }));
  // frames of chain c for the full configuration qf: [joint frame 0..n-1, tool]
  function frames(c, qf) {
    const out = [];
    let T = c.A[0];
    for (let i = 0; i < c.index.length; i++) {
      T = rotz(T, qf[c.index[i]]);
      out.push(T);
      T = mul(T, c.A[i + 1]);
    }
    out.push(T);
    return out;
  }
  const IDENT = Float64Array.from([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);

  // ---------------------------------------------------------------- state at time s
  function sampleAt(s) {
    let lo = 0, hi = F - 1;
    s = Math.min(Math.max(s, t[0]), t[F - 1]);
    while (hi - lo > 1) { const m = (lo + hi) >> 1; if (t[m] <= s) lo = m; else hi = m; }
    const h = t[hi] - t[lo], u = h > 0 ? (s - t[lo]) / h : 0;
    // cubic Hermite in q (through q and qd at the samples), linear in qd and tau
    const h00 = 2 * u ** 3 - 3 * u ** 2 + 1, h10 = u ** 3 - 2 * u ** 2 + u;
    const h01 = -2 * u ** 3 + 3 * u ** 2, h11 = u ** 3 - u ** 2;
    const q = new Float64Array(nm), qd = new Float64Array(nm), tau = new Float64Array(nm);
    for (let j = 0; j < nm; j++) {
      const a = lo * nm + j, b = hi * nm + j;
      q[j] = h00 * Q[a] + h10 * h * QD[a] + h01 * Q[b] + h11 * h * QD[b];
      qd[j] = (1 - u) * QD[a] + u * QD[b];
      tau[j] = TAU ? (1 - u) * TAU[a] + u * TAU[b] : 0;
    }
    const qf = Float64Array.from(R.q_fixed);
    moving.forEach((k, j) => { qf[k] = q[j]; });
    return { s, q, qd, tau, qf };
  }

  // ---------------------------------------------------------------- scene
  const canvas = document.getElementById("view");
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f5f7);
  const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 50);
  camera.up.set(0, 0, 1);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(2, -1.5, 3);
  scene.add(sun);
  const grid = new THREE.GridHelper(3, 30, 0x9aa0a8, 0xd4d7dc);
  grid.rotation.x = Math.PI / 2;
  scene.add(grid);
  const axes = new THREE.AxesHelper(0.25);
  scene.add(axes);

  function geometry(sh) {
    const z = sh.size;
    let g;
    if (sh.type === "cylinder") g = new THREE.CylinderGeometry(z[0], z[0], z[1], 24);
    else if (sh.type === "capsule") g = new THREE.CapsuleGeometry(z[0], z[1], 8, 24);
    else if (sh.type === "sphere") return new THREE.SphereGeometry(z[0], 24, 16);
    else if (sh.type === "box") return new THREE.BoxGeometry(z[0], z[1], z[2]);
    else if (sh.type === "halfspace") return new THREE.PlaneGeometry(2.4, 2.4); // its surface, z = 0
    else throw new Error("unknown shape type " + sh.type);
    g.rotateX(Math.PI / 2); // three's cylinders and capsules lie along y; ours along z
    return g;
  }
  function setPose(obj, T) {
    obj.matrix.set(T[0], T[1], T[2], T[3], T[4], T[5], T[6], T[7],
      T[8], T[9], T[10], T[11], T[12], T[13], T[14], T[15]);
    obj.matrixWorldNeedsUpdate = true;
  }
  function placed(mesh, T) {
    mesh.matrixAutoUpdate = false;
    setPose(mesh, T);
    scene.add(mesh);
    return mesh;
  }
  const links = D.links.map((sh) => {
    const mat = new THREE.MeshStandardMaterial({ color: 0x9fb3c8, roughness: 0.6, metalness: 0.05 });
    const mesh = placed(new THREE.Mesh(geometry(sh), mat), IDENT);
    mesh.name = "link:" + sh.name;
    return { sh, mesh, local: Float64Array.from(sh.pose) };
  });
  const hands = {};
  chains.forEach((c) => {
    const m = placed(new THREE.Mesh(new THREE.SphereGeometry(0.014, 20, 14),
      new THREE.MeshStandardMaterial({ color: 0x1d4ed8 })), IDENT);
    m.name = "hand:" + c.tool;
    hands[c.tool] = m;
  });
  (D.obstacles || []).forEach((sh) => {
    const mat = new THREE.MeshStandardMaterial({ color: 0xb45309, transparent: true, opacity: 0.45,
      side: THREE.DoubleSide, depthWrite: false });
    placed(new THREE.Mesh(geometry(sh), mat), Float64Array.from(sh.pose)).name = "obstacle:" + sh.name;
  });
  const held = (D.held || []).filter((sh) => sh.chain >= 0).map((sh) => {
    const mat = new THREE.MeshStandardMaterial({ color: 0x7c3aed, roughness: 0.5 });
    const mesh = placed(new THREE.Mesh(geometry(sh), mat), IDENT);
    mesh.name = "held:" + sh.name;
    return { sh, mesh, local: Float64Array.from(sh.pose) };
  });
  function polyline(b64, color, dashed) {
    const p = decode(b64, Float32Array);
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(p, 3));
    const mat = dashed ? new THREE.LineDashedMaterial({ color, dashSize: 0.01, gapSize: 0.006 })
      : new THREE.LineBasicMaterial({ color });
    const line = new THREE.Line(g, mat);
    if (dashed) line.computeLineDistances();
    scene.add(line);
    return line;
  }
  const pathLines = { commanded: [], simulated: [] };
  Object.entries(D.paths.commanded || {}).forEach(([h, b]) => {
    const l = polyline(b, 0x2563eb, false); l.name = "commanded:" + h; pathLines.commanded.push(l);
  });
  Object.entries(D.paths.simulated || {}).forEach(([h, b]) => {
    const l = polyline(b, 0xdc2626, true); l.name = "simulated:" + h; pathLines.simulated.push(l);
  });
  Object.entries(D.waypoints || {}).forEach(([h, pts]) => {
    pts.forEach((p, i) => {
      const m = new THREE.Mesh(new THREE.SphereGeometry(0.01, 16, 12),
        new THREE.MeshStandardMaterial({ color: 0xdb2777 }));
      m.position.set(p[0], p[1], p[2]);
      m.name = "waypoint:" + h + ":" + i;
      scene.add(m);
    });
  });

  // ---------------------------------------------------------------- colour by limit ratio
  const cOk = new THREE.Color(0x9fb3c8), cMid = new THREE.Color(0xf59e0b), cBad = new THREE.Color(0xdc2626);
  function ratioColour(r, out) {
    // below half the limit the link keeps its colour; from 0.5 to 1 it goes amber, then red
    if (r <= 0.5) return out.copy(cOk);
    if (r <= 0.9) return out.copy(cOk).lerp(cMid, (r - 0.5) / 0.4);
    return out.copy(cMid).lerp(cBad, Math.min((r - 0.9) / 0.1, 1));
  }

  // ---------------------------------------------------------------- panel
  const $ = (id) => document.getElementById(id);
  const rows = $("joints");
  const bars = D.motion.joints.map((j, k) => {
    const tr = document.createElement("tr");
    tr.innerHTML = `<td class="jn"></td><td class="num qv"></td>` +
      `<td><div class="bar"><div class="fill v"></div></div><span class="num rv"></span></td>` +
      (TAU ? `<td><div class="bar"><div class="fill e"></div></div><span class="num re"></span></td>` : "");
    tr.querySelector(".jn").textContent = j; // a name from the robot file, never markup
    rows.appendChild(tr);
    return { q: tr.querySelector(".qv"), v: tr.querySelector(".v"), rv: tr.querySelector(".rv"),
      e: tr.querySelector(".e"), re: tr.querySelector(".re") };
  });
  if (!TAU) $("tauhead").remove();

  // ---------------------------------------------------------------- update
  const state = { time: t[0], playing: false, speed: 1, ratios: new Float64Array(nm) };
  function update(s) {
    const st = sampleAt(s);
    state.time = st.s;
    const fr = chains.map((c) => frames(c, st.qf));
    for (let j = 0; j < nm; j++) {
      const rv = Math.abs(st.qd[j]) / vel[j];
      const re = TAU ? Math.abs(st.tau[j]) / eff[j] : 0;
      state.ratios[j] = Math.max(rv, re);
      const b = bars[j];
      b.q.textContent = (st.q[j] * 180 / Math.PI).toFixed(1) + "\u00b0";
      b.v.style.width = Math.min(100, 100 * rv).toFixed(1) + "%";
      b.v.style.background = ratioColour(rv, new THREE.Color()).getStyle();
      b.rv.textContent = rv.toFixed(2);
      if (TAU) {
        b.e.style.width = Math.min(100, 100 * re).toFixed(1) + "%";
        b.e.style.background = ratioColour(re, new THREE.Color()).getStyle();
        b.re.textContent = re.toFixed(2);
      }
    }
    links.forEach((L) => {
      const T = L.sh.chain < 0 ? IDENT : fr[L.sh.chain][L.sh.frame];
      setPose(L.mesh, mul(T, L.local));
      let r = 0;
      L.sh.joints.forEach((k) => { r = Math.max(r, state.ratios[k]); });
      ratioColour(r, L.mesh.material.color);
    });
    held.forEach((H) => setPose(H.mesh, mul(fr[H.sh.chain][H.sh.frame], H.local)));
    chains.forEach((c, i) => setPose(hands[c.tool], fr[i][fr[i].length - 1]));
    $("time").value = String(st.s);
    $("clock").textContent = st.s.toFixed(3) + " / " + t[F - 1].toFixed(3) + " s";
    render();
  }
  let pending = false;
  function render() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => { pending = false; draw(); });
  }
  function draw() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * renderer.getPixelRatio()) ||
      canvas.height !== Math.round(h * renderer.getPixelRatio())) {
      renderer.setSize(w, h, false);
      camera.aspect = w / Math.max(h, 1);
      camera.updateProjectionMatrix();
    }
    renderer.render(scene, camera);
  }

  // ---------------------------------------------------------------- camera views
  const target = new THREE.Vector3().fromArray(D.view.target);
  const dist = D.view.distance;
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.target.copy(target);
  controls.addEventListener("change", render);
  const VIEWS = { front: [1, 0, 0], side: [0, -1, 0], top: [-1e-3, 0, 1], iso: [0.75, -0.55, 0.4] };
  function view(name) {
    const d = new THREE.Vector3().fromArray(VIEWS[name]).normalize().multiplyScalar(dist);
    camera.position.copy(target).add(d);
    controls.target.copy(target);
    camera.lookAt(target);
    controls.update();
    render();
  }

  // ---------------------------------------------------------------- controls
  const slider = $("time");
  slider.min = String(t[0]);
  slider.max = String(t[F - 1]);
  slider.step = "0.001";
  slider.addEventListener("input", () => { pause(); update(parseFloat(slider.value)); });
  const play = $("play");
  function pause() { state.playing = false; play.textContent = "\u25b6 play"; }
  let last = null;
  function tick(now) {
    if (!state.playing) return;
    if (last !== null) {
      let s = state.time + state.speed * (now - last) / 1000;
      if (s > t[F - 1]) s = t[0];
      update(s);
    }
    last = now;
    requestAnimationFrame(tick);
  }
  play.addEventListener("click", () => {
    if (state.playing) { pause(); return; }
    state.playing = true;
    play.textContent = "\u275a\u275a pause";
    if (state.time >= t[F - 1]) state.time = t[0];
    last = null;
    requestAnimationFrame(tick);
  });
  $("speed").addEventListener("change", (e) => { state.speed = parseFloat(e.target.value); });
  document.querySelectorAll("button[data-view]").forEach((b) =>
    b.addEventListener("click", () => view(b.dataset.view)));
  $("showcmd").addEventListener("change", (e) => {
    pathLines.commanded.forEach((l) => { l.visible = e.target.checked; }); render();
  });
  $("showsim").addEventListener("change", (e) => {
    pathLines.simulated.forEach((l) => { l.visible = e.target.checked; }); render();
  });
  if (!pathLines.simulated.length) $("simlabel").remove();
  window.addEventListener("resize", render);
  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT" && e.target.type !== "range") return;
    if (e.key === " ") { e.preventDefault(); play.click(); }
  });

  // ---------------------------------------------------------------- text
  $("title").textContent = D.title;
  $("subtitle").textContent = D.subtitle;
  document.title = "armplan: " + D.title;

  // what the tests (and a curious reader in the console) can ask the page
  window.armplanViewer = {
    data: D, scene, camera, renderer, state,
    setTime(s) { pause(); update(s); draw(); return state.time; },
    view(name) { view(name); draw(); },
    timeRange() { return [t[0], t[F - 1]]; },
    // the drawn hand (tool frame origin) in the robot base frame, read from the scene graph
    handPosition(name) {
      scene.updateMatrixWorld(true);
      const v = new THREE.Vector3().setFromMatrixPosition(hands[name].matrixWorld);
      return [v.x, v.y, v.z];
    },
    draw,
  };
  view("iso");
  update(t[0]);
  draw();
  window.armplanViewer.ready = true;
})();
