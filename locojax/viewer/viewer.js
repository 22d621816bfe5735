// locojax walk viewer: a small perspective renderer on a 2D canvas.
//
// The scene (joint positions in mm, footprints, placement offsets) is the JSON in
// <script id="locojax-data">, computed by locojax.viewer in Python. World axes are those
// of the mocap: y up, ground plane (x, z), metres. The camera is a pinhole orbiting a
// target point: eye = target + distance * (cos(pitch) sin(yaw), sin(pitch), cos(pitch) cos(yaw)),
// screen = centre + focal * (x_cam, -y_cam) / z_cam with focal = (height / 2) / tan(fovY / 2).
// Lines are clipped against a near plane in camera space, then drawn back to front by
// object (ground, paths, footprints, shadows, skeletons sorted by depth).
(function () {
  "use strict";

  var data = JSON.parse(document.getElementById("locojax-data").textContent);
  var NEAR = 0.05;
  var FOV_Y = 45 * Math.PI / 180;
  var BACKGROUND = "#f4f2ee";
  var CONTACT = "#e03131";

  // ------------------------------------------------------------------ scene

  function prepare(w, k) {
    var nj = w.jointNames.length, ne = w.endParents.length, n = w.frameCount;
    var pos = new Float64Array(w.positions.length);
    for (var i = 0; i < pos.length; i++) pos[i] = w.positions[i] / 1000;
    var ends = new Float64Array(w.endPositions.length);
    for (i = 0; i < ends.length; i++) ends[i] = w.endPositions[i] / 1000;
    var head = -1;
    for (i = 0; i < nj; i++) if (/^head$/i.test(w.jointNames[i])) head = i;
    if (head < 0) for (i = 0; i < nj; i++) if (/head/i.test(w.jointNames[i])) { head = i; break; }
    var headEnd = w.endParents.indexOf(head);
    var meanRootY = 0;
    for (i = 0; i < n; i++) meanRootY += pos[i * nj * 3 + 1];
    meanRootY /= Math.max(n, 1);
    var path = null;
    if (w.path) {
      path = [];
      for (i = 0; i + 1 < w.path.length; i += 2) path.push([w.path[i] / 1000, w.path[i + 1] / 1000]);
    }
    return {
      index: k, label: w.label, colour: w.colour, frameTime: w.frameTime, n: n, nj: nj, ne: ne,
      parents: w.parents, endParents: w.endParents, pos: pos, ends: ends, offset: w.offset,
      head: head, headEnd: headEnd, meanRootY: meanRootY, footJoints: w.footJoints,
      footprints: w.footprints, path: path, visible: true
    };
  }

  var walks = data.walks.map(prepare);
  var ground = data.ground;
  var duration = 0, minFrameTime = Infinity;
  walks.forEach(function (w) {
    duration = Math.max(duration, (w.n - 1) * w.frameTime);
    minFrameTime = Math.min(minFrameTime, w.frameTime);
  });

  function frameOf(w, t) {
    return Math.max(0, Math.min(w.n - 1, Math.floor(t / w.frameTime + 1e-6)));
  }

  function joint(w, f, j) { // drawn position: the walk's own coordinates plus its placement
    var b = (f * w.nj + j) * 3, o = w.offset;
    return [w.pos[b] + o[0], w.pos[b + 1] + o[1], w.pos[b + 2] + o[2]];
  }

  function endSite(w, f, e) {
    var b = (f * w.ne + e) * 3, o = w.offset;
    return [w.ends[b] + o[0], w.ends[b + 1] + o[1], w.ends[b + 2] + o[2]];
  }

  // Scene bounds on the ground (x, z), offsets included, for the grid and the overview camera.
  var bounds = [Infinity, -Infinity, Infinity, -Infinity];
  walks.forEach(function (w) {
    for (var f = 0; f < w.n; f++) {
      var r = joint(w, f, 0);
      bounds[0] = Math.min(bounds[0], r[0]); bounds[1] = Math.max(bounds[1], r[0]);
      bounds[2] = Math.min(bounds[2], r[2]); bounds[3] = Math.max(bounds[3], r[2]);
    }
  });

  // ------------------------------------------------------------------ camera

  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function unit(a) { var l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }

  var cam = { yaw: 0, pitch: 0.2, distance: 4.5, pan: [0, 0, 0], follow: true };

  function defaultCamera() {
    // Three-quarter view of the first walk: from its side and a little ahead of it.
    var w = walks[0], a = joint(w, 0, 0), b = joint(w, w.n - 1, 0);
    var dx = b[0] - a[0], dz = b[2] - a[2], l = Math.hypot(dx, dz);
    if (l < 0.3) { dx = 0; dz = 1; l = 1; }
    dx /= l; dz /= l;
    var ex = -dz * 0.87 + dx * 0.5, ez = dx * 0.87 + dz * 0.5;
    cam.yaw = Math.atan2(ex, ez);
    cam.pitch = 0.2;
    var spread = 0;
    walks.forEach(function (v) { spread = Math.max(spread, Math.hypot(v.offset[0], v.offset[2])); });
    cam.distance = 3.6 + 1.2 * spread;
    cam.pan = [0, 0, 0];
  }

  function followTarget(t) {
    var s = [0, 0, 0], m = 0, h = 0;
    walks.forEach(function (w) {
      if (!w.visible) return;
      var r = joint(w, frameOf(w, t), 0);
      s[0] += r[0]; s[2] += r[2]; h += w.meanRootY; m++;
    });
    if (!m) return [0, ground + 0.9, 0];
    return [s[0] / m, h / m, s[2] / m];
  }

  function target(t) {
    var c = cam.follow ? followTarget(t)
      : [(bounds[0] + bounds[1]) / 2, walks[0].meanRootY, (bounds[2] + bounds[3]) / 2];
    return [c[0] + cam.pan[0], c[1] + cam.pan[1], c[2] + cam.pan[2]];
  }

  var view = { width: 1, height: 1, focal: 1, eye: [0, 0, 0], target: [0, 0, 0], r: [1, 0, 0], u: [0, 1, 0], f: [0, 0, 1] };

  function setView(t) {
    var tg = target(t), cp = Math.cos(cam.pitch);
    var eye = [tg[0] + cam.distance * cp * Math.sin(cam.yaw), tg[1] + cam.distance * Math.sin(cam.pitch),
               tg[2] + cam.distance * cp * Math.cos(cam.yaw)];
    var f = unit(sub(tg, eye)), r = unit(cross(f, [0, 1, 0])), u = cross(r, f);
    view.eye = eye; view.target = tg; view.f = f; view.r = r; view.u = u;
    view.focal = (view.height / 2) / Math.tan(FOV_Y / 2);
  }

  function toCamera(p) {
    var d = sub(p, view.eye);
    return [dot(d, view.r), dot(d, view.u), dot(d, view.f)];
  }

  function toScreen(c) {
    return [view.width / 2 + view.focal * c[0] / c[2], view.height / 2 - view.focal * c[1] / c[2]];
  }

  function project(p) { var c = toCamera(p); return c[2] > NEAR ? toScreen(c) : null; }

  // Segment in screen coordinates, clipped at the near plane; null if wholly behind.
  function segment(a, b) {
    var ca = toCamera(a), cb = toCamera(b);
    if (ca[2] <= NEAR && cb[2] <= NEAR) return null;
    if (ca[2] <= NEAR || cb[2] <= NEAR) {
      var s = (NEAR - ca[2]) / (cb[2] - ca[2]);
      var m = [ca[0] + s * (cb[0] - ca[0]), ca[1] + s * (cb[1] - ca[1]), NEAR];
      if (ca[2] <= NEAR) ca = m; else cb = m;
    }
    return [toScreen(ca), toScreen(cb), (ca[2] + cb[2]) / 2];
  }

  // ------------------------------------------------------------------ drawing

  var canvas = document.getElementById("view");
  var ctx = canvas.getContext("2d");

  function resize() {
    var dpr = window.devicePixelRatio || 1, box = canvas.getBoundingClientRect();
    view.width = Math.max(1, box.width); view.height = Math.max(1, box.height);
    canvas.width = Math.round(view.width * dpr); canvas.height = Math.round(view.height * dpr);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    dirty = true;
  }

  function line(a, b, colour, width, alpha) {
    var s = segment(a, b);
    if (!s) return;
    ctx.globalAlpha = alpha === undefined ? 1 : alpha;
    ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(s[0][0], s[0][1]); ctx.lineTo(s[1][0], s[1][1]); ctx.stroke();
    ctx.globalAlpha = 1;
  }

  function polyline(points, colour, width, alpha, dash) {
    ctx.save();
    ctx.globalAlpha = alpha; ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.lineJoin = "round"; ctx.lineCap = "round";
    if (dash) ctx.setLineDash(dash);
    ctx.beginPath();
    var open = false;
    for (var i = 0; i + 1 < points.length; i++) {
      var s = segment(points[i], points[i + 1]);
      if (!s) { open = false; continue; }
      if (!open) { ctx.moveTo(s[0][0], s[0][1]); open = true; }
      ctx.lineTo(s[1][0], s[1][1]);
    }
    ctx.stroke();
    ctx.restore();
  }

  function drawGrid(tg) {
    // 0.5 m squares around the target (follow) or the scene, fading with distance.
    var R = cam.follow ? 8 : Math.max(6, 0.7 * Math.hypot(bounds[1] - bounds[0], bounds[3] - bounds[2]) + 3);
    var cx = Math.round(tg[0]), cz = Math.round(tg[2]), step = 0.5;
    for (var i = -R; i <= R + 1e-9; i += step) {
      var major = Math.abs(i - Math.round(i)) < 1e-9;
      var colour = major ? "#a9a397" : "#cdc8bd", width = major ? 1.1 : 0.8;
      for (var k = -R; k < R - 1e-9; k += 1) {
        var fade = 1 - Math.min(1, Math.hypot(i, k + 0.5) / R);
        if (fade <= 0) continue;
        line([cx + i, ground, cz + k], [cx + i, ground, cz + k + 1], colour, width, fade);
        line([cx + k, ground, cz + i], [cx + k + 1, ground, cz + i], colour, width, fade);
      }
    }
  }

  function drawPaths(w, f) {
    var y = ground + 0.002, o = w.offset, pts = [], done = [];
    if (w.path) {
      polyline(w.path.map(function (p) { return [p[0] + o[0], y, p[1] + o[2]]; }), "#555", 1.2, 0.6, [6, 5]);
    }
    var step = Math.max(1, Math.floor(w.n / 600));
    for (var i = 0; i < w.n; i += step) {
      var r = joint(w, i, 0), p = [r[0], y, r[2]];
      pts.push(p);
      if (i <= f) done.push(p);
    }
    var cur = joint(w, f, 0);
    done.push([cur[0], y, cur[2]]);
    polyline(pts, w.colour, 1.5, 0.25);
    polyline(done, w.colour, 2.2, 0.8);
  }

  function drawFootprints(w, f) {
    var y = ground + 0.003, o = w.offset;
    w.footprints.forEach(function (fp) {
      if (fp.start > f) return;
      var active = fp.end >= f;
      var hx = fp.heel[0] / 1000 + o[0], hz = fp.heel[1] / 1000 + o[2];
      var tx = fp.toe[0] / 1000 + o[0], tz = fp.toe[1] / 1000 + o[2];
      var dx = tx - hx, dz = tz - hz, l = Math.hypot(dx, dz);
      if (l < 0.02) { dx = 0; dz = 1; l = 1; }
      dx /= l; dz /= l;
      var nx = -dz * 0.05, nz = dx * 0.05;       // half width 5 cm
      var bx = hx - dx * 0.06, bz = hz - dz * 0.06; // heel 6 cm behind the ankle
      var ex = tx + dx * 0.04, ez = tz + dz * 0.04; // 4 cm past the toe joint
      var quad = [[bx + nx, y, bz + nz], [ex + nx * 0.8, y, ez + nz * 0.8], [ex - nx * 0.8, y, ez - nz * 0.8], [bx - nx, y, bz - nz]];
      var pts = quad.map(project);
      if (pts.some(function (p) { return p === null; })) return;
      ctx.globalAlpha = active ? 0.8 : 0.4;
      ctx.fillStyle = active ? CONTACT : w.colour;
      ctx.beginPath(); ctx.moveTo(pts[0][0], pts[0][1]);
      for (var i = 1; i < 4; i++) ctx.lineTo(pts[i][0], pts[i][1]);
      ctx.closePath(); ctx.fill();
      ctx.globalAlpha = 1;
    });
  }

  function bones(w, f) { // [a, b] world points of every bone, end sites included
    var out = [], j, e;
    for (j = 1; j < w.nj; j++) out.push([joint(w, f, w.parents[j]), joint(w, f, j)]);
    for (e = 0; e < w.ne; e++) if (e !== w.headEnd) out.push([joint(w, f, w.endParents[e]), endSite(w, f, e)]);
    return out;
  }

  function drawShadow(w, f) {
    ctx.save(); ctx.lineCap = "round";
    bones(w, f).forEach(function (b) {
      line([b[0][0], ground, b[0][2]], [b[1][0], ground, b[1][2]], "#000", 3, 0.1);
    });
    ctx.restore();
  }

  function drawSkeleton(w, f) {
    ctx.save(); ctx.lineCap = "round";
    var list = bones(w, f).map(function (b) { return segment(b[0], b[1]); }).filter(Boolean);
    list.sort(function (a, b) { return b[2] - a[2]; });
    list.forEach(function (s) {
      ctx.strokeStyle = w.colour;
      ctx.lineWidth = Math.max(1.5, Math.min(7, view.focal * 0.028 / s[2]));
      ctx.beginPath(); ctx.moveTo(s[0][0], s[0][1]); ctx.lineTo(s[1][0], s[1][1]); ctx.stroke();
    });
    var top = null;
    if (w.head >= 0) {
      var hp = joint(w, f, w.head);
      if (w.headEnd >= 0) { var he = endSite(w, f, w.headEnd); hp = [(hp[0] + he[0]) / 2, (hp[1] + he[1]) / 2, (hp[2] + he[2]) / 2]; }
      var c = toCamera(hp);
      if (c[2] > NEAR) {
        var s = toScreen(c), r = view.focal * 0.085 / c[2];
        ctx.fillStyle = w.colour; ctx.beginPath(); ctx.arc(s[0], s[1], r, 0, 2 * Math.PI); ctx.fill();
        top = [s[0], s[1] - r];
      }
    }
    // Planted feet (the footprint under them is active): contact markers on the foot joints.
    w.footprints.forEach(function (fp) {
      if (fp.start > f || fp.end < f) return;
      w.footJoints[fp.foot].forEach(function (j) {
        var c = toCamera(joint(w, f, j));
        if (c[2] <= NEAR) return;
        var s = toScreen(c), r = Math.max(2.5, view.focal * 0.025 / c[2]);
        ctx.fillStyle = CONTACT; ctx.beginPath(); ctx.arc(s[0], s[1], r, 0, 2 * Math.PI); ctx.fill();
      });
    });
    if (top && walks.length > 1) {
      ctx.fillStyle = w.colour; ctx.font = "12px system-ui, sans-serif"; ctx.textAlign = "center";
      ctx.fillText(w.label, top[0], top[1] - 6);
    }
    ctx.restore();
  }

  var time = 0, playing = true, speed = 1, dirty = true, draws = 0;

  function draw() {
    setView(time);
    ctx.fillStyle = BACKGROUND;
    ctx.fillRect(0, 0, view.width, view.height);
    drawGrid(view.target);
    var shown = walks.filter(function (w) { return w.visible; });
    shown.forEach(function (w) { drawPaths(w, frameOf(w, time)); });
    shown.forEach(function (w) { drawFootprints(w, frameOf(w, time)); });
    shown.forEach(function (w) { drawShadow(w, frameOf(w, time)); });
    shown.map(function (w) { return [toCamera(joint(w, frameOf(w, time), 0))[2], w]; })
      .sort(function (a, b) { return b[0] - a[0]; })
      .forEach(function (p) { drawSkeleton(p[1], frameOf(p[1], time)); });
    draws++;
    document.body.dataset.draws = String(draws);
  }

  // ------------------------------------------------------------------ controls

  var playButton = document.getElementById("play");
  var slider = document.getElementById("time");
  var clock = document.getElementById("clock");
  var steps = Math.max(1, Math.round(duration / minFrameTime));
  slider.max = String(steps);

  function setTime(t) {
    time = Math.max(0, Math.min(duration, t));
    slider.value = String(Math.round(time / minFrameTime));
    clock.textContent = time.toFixed(2) + " s";
    dirty = true;
  }

  function setPlaying(p) {
    playing = p;
    playButton.textContent = p ? "pause" : "play";
    if (p && time >= duration) setTime(0);
    last = null;
  }

  playButton.addEventListener("click", function () { setPlaying(!playing); });
  slider.addEventListener("input", function () { setPlaying(false); setTime(Number(slider.value) * minFrameTime); });
  document.getElementById("speed").addEventListener("change", function (e) { speed = Number(e.target.value); });
  document.getElementById("follow").addEventListener("change", function (e) { cam.follow = e.target.checked; cam.pan = [0, 0, 0]; dirty = true; });
  document.getElementById("reset").addEventListener("click", function () {
    defaultCamera(); cam.follow = document.getElementById("follow").checked; dirty = true;
  });
  var loop = document.getElementById("loop");
  window.addEventListener("keydown", function (e) {
    // Focused controls handle their own keys (space on a button clicks it, arrows move the slider).
    if (/^(SELECT|INPUT|BUTTON)$/.test(e.target.tagName)) return;
    if (e.key === " ") { setPlaying(!playing); e.preventDefault(); }
    else if (e.key === "ArrowRight") { setPlaying(false); setTime(time + minFrameTime); e.preventDefault(); }
    else if (e.key === "ArrowLeft") { setPlaying(false); setTime(time - minFrameTime); e.preventDefault(); }
  });

  var drag = null;
  canvas.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button !== 0 };
    canvas.setPointerCapture(e.pointerId); canvas.classList.add("dragging");
  });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) return;
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) { // move the target in the ground plane, along the screen's axes
      var k = cam.distance / view.focal, fx = view.f[0], fz = view.f[2], l = Math.hypot(fx, fz) || 1;
      cam.pan[0] += -dx * k * view.r[0] + dy * k * fx / l;
      cam.pan[2] += -dx * k * view.r[2] + dy * k * fz / l;
    } else {
      cam.yaw -= dx * 0.008;
      cam.pitch = Math.max(-0.1, Math.min(1.45, cam.pitch + dy * 0.006));
    }
    dirty = true;
  });
  function endDrag() { drag = null; canvas.classList.remove("dragging"); }
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  canvas.addEventListener("wheel", function (e) {
    cam.distance = Math.max(0.5, Math.min(200, cam.distance * Math.exp(e.deltaY * 0.001)));
    dirty = true; e.preventDefault();
  }, { passive: false });

  var legend = document.getElementById("legend");
  walks.forEach(function (w) {
    var row = document.createElement("div");
    row.className = "walk";
    row.dataset.walk = String(w.index);
    row.dataset.label = w.label;
    row.dataset.frameCount = String(w.n);
    row.dataset.jointCount = String(w.nj);
    row.dataset.frameTime = String(w.frameTime);
    row.title = "click to show / hide";
    var sw = document.createElement("span");
    sw.className = "swatch"; sw.style.background = w.colour;
    var name = document.createElement("span");
    name.textContent = w.label + "  (" + w.n + " frames, " + ((w.n - 1) * w.frameTime).toFixed(2) + " s)";
    row.appendChild(sw); row.appendChild(name);
    row.addEventListener("click", function () { w.visible = !w.visible; row.classList.toggle("hidden", !w.visible); dirty = true; });
    legend.appendChild(row);
  });
  document.body.dataset.walkCount = String(walks.length);
  document.body.dataset.layout = data.layout;

  var last = null;
  function tick(now) {
    if (playing) {
      if (last !== null) {
        var t = time + speed * (now - last) / 1000;
        if (t > duration) { if (loop.checked) t = duration > 0 ? t % duration : 0; else { t = duration; setPlaying(false); } }
        setTime(t);
      }
      last = now;
    }
    if (dirty) { dirty = false; draw(); }
    window.requestAnimationFrame(tick);
  }

  // ------------------------------------------------------------------ hook for scripts and tests

  function check(w) {
    if (!(w >= 0 && w < walks.length)) throw new RangeError("walk index must be in [0, " + walks.length + "), got " + w);
    return walks[w];
  }

  window.locojaxViewer = {
    walkCount: walks.length,
    labels: walks.map(function (w) { return w.label; }),
    duration: duration,
    frameCount: function (w) { return check(w || 0).n; },
    frameTime: function (w) { return check(w || 0).frameTime; },
    jointNames: function (w) { return data.walks[check(w || 0).index].jointNames.slice(); },
    // The walk's own joint positions at a frame, metres, [[x, y, z], ...] (no placement offset).
    jointPositions: function (w, f) {
      var v = check(w || 0);
      if (!(f >= 0 && f < v.n)) throw new RangeError("frame must be in [0, " + v.n + "), got " + f);
      var out = [], b = f * v.nj * 3;
      for (var j = 0; j < v.nj; j++) out.push([v.pos[b + 3 * j], v.pos[b + 3 * j + 1], v.pos[b + 3 * j + 2]]);
      return out;
    },
    offset: function (w) { return check(w || 0).offset.slice(); },
    frame: function (w) { return frameOf(check(w || 0), time); },
    time: function () { return time; },
    setTime: function (t) { setTime(t); draw(); dirty = false; },
    setFrame: function (f, w) { setTime(f * check(w || 0).frameTime); draw(); dirty = false; },
    play: function () { setPlaying(true); },
    pause: function () { setPlaying(false); },
    playing: function () { return playing; },
    setVisible: function (w, on) { check(w).visible = !!on; draw(); },
    setCamera: function (c) {
      ["yaw", "pitch", "distance", "follow"].forEach(function (k) { if (k in c) cam[k] = c[k]; });
      document.getElementById("follow").checked = cam.follow;
      if (c.pan) cam.pan = c.pan.slice();
      draw(); dirty = false;
    },
    // What the last frame was drawn with: a pinhole camera in CSS pixels (y down on screen).
    camera: function () {
      return { eye: view.eye.slice(), target: view.target.slice(), up: [0, 1, 0], fovY: FOV_Y,
               focal: view.focal, width: view.width, height: view.height, yaw: cam.yaw,
               pitch: cam.pitch, distance: cam.distance, follow: cam.follow, background: BACKGROUND };
    },
    project: function (p) { return project(p); },
    draws: function () { return draws; }
  };

  defaultCamera();
  window.addEventListener("resize", resize);
  resize();
  setTime(0);
  draw();
  document.body.dataset.ready = "1";
  window.requestAnimationFrame(tick);
})();
