// Exosense map viewer: a clinician's view of a patient's home, served by the map server at /ui/.
// Plain browser JavaScript, no framework and nothing fetched from elsewhere: it talks only to the
// server that served it, with the bearer token the clinician pasted (kept in sessionStorage).
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
// Colours of the server's terrain overlays (eval/terrain_render.cc): viridis for elevation; red,
// pale yellow, blue for traversability 0, 0.5, 1.
const RAMPS = {
  elevation: "linear-gradient(to right, #440154, #3b528b, #21918c, #5ec962, #fde725)",
  traversability: "linear-gradient(to right, rgb(192,26,38), rgb(255,255,191), rgb(49,54,149))",
};
const SESSION_COLOURS = ["#e4572e", "#17bebb", "#76b041", "#a846a0", "#ffc914", "#2e86ab"];

const state = {
  token: sessionStorage.getItem("exo-token") || "",
  mapId: null,
  versionId: null,  // Shown version; null = latest.
  detail: null,     // MapDetail.
  rooms: [],        // RoomList.rooms.
  profile: null,
  floor: 0,
  layer: "traversability",
  roomOfKeyframe: new Map(),
  blobUrls: [],
  report: null,
  selectedKeyframe: null,
  loadSeq: 0,       // Drops answers of superseded loads.
};

// ---- Talking to the server --------------------------------------------------------------------

class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

async function api(path, { method = "GET", body, as = "json" } = {}) {
  const headers = { Authorization: "Bearer " + state.token, Accept: "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  let response;
  try {
    response = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (e) {
    throw new ApiError(0, "Cannot reach the map server at " + location.host +
      ". Check the network connection, or ask whoever runs the server whether it is up; then try again.");
  }
  if (!response.ok) {
    let text = response.statusText;
    try { text = (await response.json()).message || text; } catch (e) { /* not JSON */ }
    if (response.status === 401) {
      throw new ApiError(401, "Your access token is no longer valid (expired, revoked or mistyped): " +
        text + ". Ask your administrator for a new token and log in again.");
    }
    if (response.status === 429) throw new ApiError(429, "The server is busy; wait a moment and try again.");
    throw new ApiError(response.status, text);
  }
  if (as === "blob") return response.blob();
  return response.json();
}

function showMessage(text, kind = "error") {
  const box = $("message");
  box.textContent = text;
  box.className = "message" + (kind === "info" ? " info" : "");
  box.hidden = !text;
}

function fail(error) {
  if (!(error instanceof ApiError)) console.error(error);  // A bug here, not the server's answer.
  showMessage(error.message || String(error));
  if (error.status === 401) logout(false);
}

// ---- Pages ------------------------------------------------------------------------------------

function showPage(id) {
  for (const page of document.querySelectorAll(".page")) page.hidden = page.id !== id;
  $("logout").hidden = !state.token;
}

function logout(clearMessage = true) {
  state.token = "";
  sessionStorage.removeItem("exo-token");
  if (clearMessage) showMessage("");
  location.hash = "#/";
  route();
}

async function route() {
  takeTokenFromLink();  // Also when only the fragment changed (no new page load).
  const match = location.hash.match(/^#\/homes\/(\d+)(?:\/v\/(\d+))?/);
  if (!state.token) {
    $("crumb").textContent = "";
    showPage("login-page");
    $("token").focus();
    return;
  }
  try {
    if (match) {
      await openHome(Number(match[1]), match[2] ? Number(match[2]) : null);
    } else {
      await listHomes();
    }
  } catch (e) {
    fail(e);
  }
}

async function listHomes() {
  const list = await api("/v1/maps");
  $("crumb").textContent = "";
  const ul = $("homes");
  ul.replaceChildren();
  for (const m of list.maps || []) {
    const li = document.createElement("li");
    const a = document.createElement("a");
    a.href = "#/homes/" + m.id;
    const name = document.createElement("strong");
    name.textContent = m.name;
    a.append(name, `${m.version_count || 0} versions · ${m.session_count || 0} sessions · ` +
      `${m.keyframe_count || 0} keyframes`);
    li.append(a);
    ul.append(li);
  }
  if (!ul.children.length) {
    ul.textContent = "No homes are assigned to this token.";
  }
  showPage("homes-page");
}

async function openHome(mapId, versionId) {
  const seq = ++state.loadSeq;
  const query = versionId ? "?version=" + versionId : "";
  const [detail, rooms, profile] = await Promise.all([
    api(`/v1/maps/${mapId}${query}`),
    api(`/v1/maps/${mapId}/rooms${query}`),
    api(`/v1/maps/${mapId}/profile`),
  ]);
  if (seq !== state.loadSeq) return;
  if (!detail.version) {
    throw new ApiError(404, `The home "${detail.summary.name}" has no map yet: upload and commit a ` +
      "session first.");
  }
  const changedHome = state.mapId !== mapId;
  state.mapId = mapId;
  state.versionId = versionId;
  state.detail = detail;
  state.rooms = rooms.rooms || [];
  state.profile = profile;
  state.report = null;
  state.roomOfKeyframe = new Map();
  for (const r of state.rooms) for (const k of r.keyframe_ids || []) state.roomOfKeyframe.set(String(k), r);
  const floors = [...new Set(state.rooms.map((r) => r.floor || 0))].sort((a, b) => a - b);
  if (changedHome || !floors.includes(state.floor)) state.floor = floors.length ? floors[0] : 0;
  $("crumb").textContent = `${detail.summary.name} · version ${detail.version ? detail.version.id : "-"}`;
  $("stride").value = profile.stride_m.toFixed(2);
  $("step").value = profile.step_height_m.toFixed(2);
  $("profile-status").textContent = profile.is_default
    ? "No profile saved for this patient yet: showing the defaults."
    : `Saved by ${profile.updated_by} on ${new Date(profile.updated_at_s * 1000).toLocaleString()}.`;
  $("report").replaceChildren();
  renderFloors(floors);
  renderVersions();
  renderStartChoices();
  showPage("home-page");
  await drawFloor();
}

// ---- The floor plan ---------------------------------------------------------------------------

function el(name, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.append(node);
  return node;
}

function keyframesOnFloor() {
  return (state.detail.keyframes || []).filter((k) => {
    const room = state.roomOfKeyframe.get(String(k.id));
    return (room ? room.floor || 0 : 0) === state.floor;
  });
}

function floorRooms() {
  return state.rooms.filter((r) => (r.floor || 0) === state.floor);
}

// The convex hull of points [x, y] (monotone chain).
function hull(points) {
  const p = [...points].sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  if (p.length < 3) return p;
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [], upper = [];
  for (const q of p) {
    while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], q) <= 0) lower.pop();
    lower.push(q);
  }
  for (const q of p.reverse()) {
    while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], q) <= 0) upper.pop();
    upper.push(q);
  }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}

function floorBounds(rooms, keyframes) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  const grow = (x, y) => { x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y); };
  for (const r of rooms) {
    if (!r.terrain) continue;
    const g = r.terrain;
    grow(g.origin_x_m, g.origin_y_m);
    grow(g.origin_x_m + g.size_x * g.resolution_m, g.origin_y_m + g.size_y * g.resolution_m);
  }
  for (const k of keyframes) grow(k.T_world_body.tx, k.T_world_body.ty);
  if (!isFinite(x0)) return [0, 0, 1, 1];
  return [x0 - 0.3, y0 - 0.3, x1 + 0.3, y1 + 0.3];
}

function overlayUrl(room, range) {
  let url = `/v1/maps/${state.mapId}/rooms/${room.room_id}/terrain?version=${state.detail.version.id}` +
    `&format=overlay&layer=${state.layer}`;
  if (state.layer === "traversability") {
    url += `&stride=${state.profile.stride_m}&step=${state.profile.step_height_m}`;
  } else {
    url += `&min=${range[0].toFixed(3)}&max=${range[1].toFixed(3)}`;
  }
  return url;
}

async function drawFloor() {
  const seq = state.loadSeq;
  for (const u of state.blobUrls) URL.revokeObjectURL(u);
  state.blobUrls = [];
  const svg = $("plan");
  svg.replaceChildren();
  const rooms = floorRooms();
  const keyframes = keyframesOnFloor();
  const [x0, y0, x1, y1] = floorBounds(rooms, keyframes);
  // World (x, y) is drawn at (x, -y): north up.
  svg.setAttribute("viewBox", `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  const terrainLayer = el("g", { id: "terrain" }, svg);
  const outlines = el("g", { id: "outlines" }, svg);
  const paths = el("g", { id: "trajectories" }, svg);
  const marks = el("g", { id: "marks" }, svg);
  const labels = el("g", { id: "labels" }, svg);
  renderRoomsPanel(rooms);

  // Room outlines (the hull of where the walker went) and labels.
  const byId = new Map((state.detail.keyframes || []).map((k) => [k.id, k]));
  for (const r of rooms) {
    const pts = (r.keyframe_ids || []).map((id) => byId.get(String(id)))
      .filter(Boolean).map((k) => [k.T_world_body.tx, k.T_world_body.ty]);
    if (!pts.length) continue;
    const h = hull(pts);
    el("polygon", {
      class: "room-outline", points: h.map(([x, y]) => `${x},${-y}`).join(" "),
      "stroke-width": 0.03, "data-room": r.room_id,
    }, outlines);
    const cx = pts.reduce((s, p) => s + p[0], 0) / pts.length;
    const cy = pts.reduce((s, p) => s + p[1], 0) / pts.length;
    const text = el("text", { class: "room-label", x: cx, y: -cy, "text-anchor": "middle", "data-room": r.room_id }, labels);
    text.textContent = r.label.replace(/_/g, " ");
    text.addEventListener("click", () => { selectTab("rooms"); const input = $("label-" + r.room_id); if (input) input.focus(); });
  }

  // Trajectories of each session, keyframes as points to click.
  if ($("show-trajectories").checked) {
    const bySession = new Map();
    for (const k of keyframes) {
      if (!bySession.has(k.session_id)) bySession.set(k.session_id, []);
      bySession.get(k.session_id).push(k);
    }
    let c = 0;
    for (const [session, list] of bySession) {
      const colour = SESSION_COLOURS[c++ % SESSION_COLOURS.length];
      list.sort((a, b) => a.seq - b.seq);
      el("polyline", {
        class: "trajectory", stroke: colour, "data-session": session,
        points: list.map((k) => `${k.T_world_body.tx},${-k.T_world_body.ty}`).join(" "),
      }, paths);
      for (const k of list) {
        const dot = el("circle", {
          class: "kf" + (state.selectedKeyframe === k.id ? " selected" : ""), r: 0.07, fill: colour,
          cx: k.T_world_body.tx, cy: -k.T_world_body.ty, "data-keyframe": k.id,
        }, paths);
        dot.addEventListener("click", () => showPhoto(k));
      }
    }
  }
  drawReportMarks(marks);
  updateScale();

  // Terrain overlays, one per room, placed at their grids.
  const withTerrain = rooms.filter((r) => r.terrain);
  const range = [Math.min(...withTerrain.map((r) => r.terrain_low_m || 0)),
    Math.max(...withTerrain.map((r) => r.terrain_high_m || 0))];
  if (!(range[1] > range[0])) range[1] = range[0] + 0.1;
  renderLegend(range);
  if (state.layer === "none") {
    $("floor-stats").textContent = "";
    return;
  }
  const started = performance.now();
  const images = await Promise.all(withTerrain.map(async (r) => {
    const blob = await api(overlayUrl(r, range), { as: "blob" });
    return { room: r, url: URL.createObjectURL(blob) };
  }));
  if (seq !== state.loadSeq) return;
  for (const { room, url } of images) {
    state.blobUrls.push(url);
    const g = room.terrain;
    el("image", {
      href: url, x: g.origin_x_m, y: -(g.origin_y_m + g.size_y * g.resolution_m),
      width: g.size_x * g.resolution_m, height: g.size_y * g.resolution_m,
      preserveAspectRatio: "none", opacity: 0.85, "data-room": room.room_id, class: "overlay",
    }, terrainLayer);
  }
  svg.dataset.overlayMs = String(Math.round(performance.now() - started));
  await floorStats(images);
}

// Traversable area of this floor for the patient, counted from the overlays' pixels (blue side of
// the ramp = traversability above 0.5). Rooms' grids overlap at doorways; each cell counts once
// per room, so the figure is an upper bound of the floor's area.
async function floorStats(images) {
  if (state.layer !== "traversability") {
    $("floor-stats").textContent = "";
    return;
  }
  let mapped = 0, traversable = 0;
  for (const { room, url } of images) {
    const img = new Image();
    img.src = url;
    await img.decode();
    const canvas = document.createElement("canvas");
    canvas.width = img.width;
    canvas.height = img.height;
    const ctx = canvas.getContext("2d");
    ctx.drawImage(img, 0, 0);
    const px = ctx.getImageData(0, 0, img.width, img.height).data;
    const cell = room.terrain.resolution_m ** 2;
    for (let i = 0; i < px.length; i += 4) {
      if (px[i + 3] === 0) continue;
      mapped += cell;
      if (px[i + 2] > px[i]) traversable += cell;
    }
  }
  const stats = $("floor-stats");
  stats.dataset.traversableM2 = traversable.toFixed(2);
  stats.dataset.mappedM2 = mapped.toFixed(2);
  stats.textContent = `Traversable for this patient (h* ${state.profile.step_height_m.toFixed(2)} m, ` +
    `s* ${state.profile.stride_m.toFixed(2)} m): ${traversable.toFixed(1)} m² of ${mapped.toFixed(1)} m² mapped ` +
    "on this floor (rooms overlapping at doorways count twice).";
}

function renderLegend(range) {
  const legend = $("legend");
  legend.replaceChildren();
  if (state.layer === "none") return;
  const ramp = document.createElement("div");
  ramp.className = "ramp";
  ramp.style.backgroundImage = RAMPS[state.layer];
  const lo = document.createElement("span"), hi = document.createElement("span");
  const title = document.createElement("strong");
  if (state.layer === "elevation") {
    title.textContent = "Height";
    lo.textContent = range[0].toFixed(2) + " m";
    hi.textContent = range[1].toFixed(2) + " m";
  } else {
    title.textContent = "Traversability";
    lo.textContent = "cannot step";
    hi.textContent = "can step";
  }
  legend.append(title, lo, ramp, hi);
}

// A 1, 2 or 5 x 10^k metre bar about a fifth of the plan's width.
function updateScale() {
  const svg = $("plan");
  const box = svg.viewBox.baseVal;
  const rect = svg.getBoundingClientRect();
  if (!box || !box.width || !rect.width) return;
  const pxPerM = Math.min(rect.width / box.width, rect.height / box.height);
  const target = rect.width / 5 / pxPerM;
  const power = Math.pow(10, Math.floor(Math.log10(target)));
  const length = [5, 2, 1].map((m) => m * power).find((v) => v <= target) || power;
  $("scale-bar").style.width = Math.round(length * pxPerM) + "px";
  $("scale-label").textContent = (length >= 1 ? length : length.toFixed(1)) + " m";
}

function renderFloors(floors) {
  const box = $("floors");
  box.replaceChildren();
  for (const f of floors) {
    const b = document.createElement("button");
    b.type = "button";
    b.dataset.floor = f;
    b.textContent = f === 0 ? "Ground floor" : `Floor ${f}`;
    b.setAttribute("aria-pressed", String(f === state.floor));
    b.addEventListener("click", () => {
      state.floor = f;
      for (const o of box.children) o.setAttribute("aria-pressed", String(Number(o.dataset.floor) === f));
      drawFloor().catch(fail);
    });
    box.append(b);
  }
}

function renderRoomsPanel(rooms) {
  const ul = $("rooms");
  ul.replaceChildren();
  for (const r of rooms) {
    const li = document.createElement("li");
    const input = document.createElement("input");
    input.id = "label-" + r.room_id;
    input.value = r.label;
    input.setAttribute("aria-label", `Label of room ${r.room_id}`);
    const save = document.createElement("button");
    save.type = "button";
    save.textContent = "Save";
    save.addEventListener("click", () => relabel(r, input.value.trim()).catch(fail));
    const info = document.createElement("span");
    info.textContent = `room ${r.room_id} · ${(r.keyframe_ids || []).length} keyframes` +
      (r.terrain ? "" : " · no terrain");
    li.append(input, save, info);
    ul.append(li);
  }
}

async function relabel(room, label) {
  if (label === room.label) return;
  const version = await api(`/v1/maps/${state.mapId}/rooms/${room.room_id}/label`, {
    method: "PUT", body: { label, version_id: state.detail.version.id },
  });
  showMessage(`Saved: room ${room.room_id} is now "${label}" in version ${version.id}.`, "info");
  location.hash = `#/homes/${state.mapId}`;  // The latest version: the new one.
  await openHome(state.mapId, null);
}

function renderVersions() {
  const select = $("version");
  select.replaceChildren();
  const versions = state.detail.versions || [];
  for (const v of [...versions].reverse()) {
    const o = document.createElement("option");
    o.value = v.id;
    o.textContent = `${v.id} · ${v.kind} · ${new Date(v.created_at_s * 1000).toLocaleDateString()}`;
    if (state.detail.version && v.id === state.detail.version.id) o.selected = true;
    select.append(o);
  }
  const ol = $("timeline");
  ol.replaceChildren();
  // What each version changed, from its first parent: the newest 20 are fetched at once.
  let diffs = 0;
  for (const v of [...versions].reverse()) {
    const li = document.createElement("li");
    if (state.detail.version && v.id === state.detail.version.id) li.className = "current";
    const head = document.createElement("div");
    const kind = document.createElement("span");
    kind.className = "kind";
    kind.textContent = `Version ${v.id}: ${v.kind === "session" ? "session " + v.session_id + " recorded" : v.kind}`;
    head.append(kind, ` · ${new Date(v.created_at_s * 1000).toLocaleString()} · ${v.keyframe_count || 0} keyframes`);
    const desc = document.createElement("div");
    desc.className = "changes";
    desc.textContent = v.description || "";
    const changes = document.createElement("div");
    changes.className = "changes";
    changes.dataset.version = v.id;
    li.append(head, desc, changes);
    const parent = (v.parent_ids || [])[0];
    if (parent && diffs++ >= 20) {
      changes.textContent = `Changes not loaded (only the 20 newest versions are compared); see GET /v1/maps/${state.mapId}/versions/${parent}/diff/${v.id}.`;
    } else if (parent) {
      api(`/v1/maps/${state.mapId}/versions/${parent}/diff/${v.id}`).then((d) => {
        const parts = [];
        if ((d.added_keyframe_ids || []).length) parts.push(`${d.added_keyframe_ids.length} keyframes added`);
        if ((d.removed_keyframe_ids || []).length) parts.push(`${d.removed_keyframe_ids.length} removed`);
        if ((d.moved || []).length) parts.push(`${d.moved.length} moved`);
        for (const r of d.rooms || []) {
          parts.push(!r.label_a ? `room ${r.room_id} (${r.label_b}) added`
            : !r.label_b ? `room ${r.room_id} (${r.label_a}) removed`
              : `room ${r.room_id} relabelled ${r.label_a} → ${r.label_b}`);
        }
        changes.textContent = "Changes from version " + parent + ": " + (parts.join(", ") || "none");
      }).catch(() => { changes.textContent = ""; });
    } else {
      changes.textContent = "First version of this home.";
    }
    ol.append(li);
  }
}

async function showPhoto(k) {
  state.selectedKeyframe = k.id;
  for (const c of document.querySelectorAll("circle.kf")) {
    c.classList.toggle("selected", c.dataset.keyframe === k.id);
  }
  selectTab("photo");
  const blob = await api(`/v1/maps/${state.mapId}/keyframes/${k.id}/image`, { as: "blob" }).catch(fail);
  if (!blob) return;
  const img = $("photo");
  if (img.src) URL.revokeObjectURL(img.src);
  img.src = URL.createObjectURL(blob);
  img.hidden = false;
  const room = state.roomOfKeyframe.get(String(k.id));
  img.alt = `Keyframe ${k.id}` + (room ? ` in the ${room.label.replace(/_/g, " ")}` : "");
  $("photo-caption").textContent = `Keyframe ${k.id} of session ${k.session_id}` +
    (room ? `, ${room.label.replace(/_/g, " ")}` : "") +
    `, at (${k.T_world_body.tx.toFixed(2)}, ${k.T_world_body.ty.toFixed(2)}) m.`;
}

// ---- Accessibility report ---------------------------------------------------------------------

function renderStartChoices() {
  const select = $("start");
  select.replaceChildren();
  const auto = document.createElement("option");
  auto.value = "";
  auto.textContent = "where the first recording began";
  select.append(auto);
  for (const r of state.rooms) {
    if (!r.terrain) continue;
    const o = document.createElement("option");
    o.value = r.room_id;
    o.textContent = `${r.label.replace(/_/g, " ")} (room ${r.room_id}, ${r.floor === 0 ? "ground floor" : "floor " + r.floor})`;
    select.append(o);
  }
}

async function computeReport() {
  const start = $("start").value;
  const report = await api(`/v1/maps/${state.mapId}/accessibility?version=${state.detail.version.id}` +
    `&stride=${state.profile.stride_m}&step=${state.profile.step_height_m}` + (start ? `&start=${start}` : ""));
  state.report = report;
  const box = $("report");
  box.replaceChildren();
  const startRoom = state.rooms.find((r) => r.room_id === report.start_room_id);
  const title = document.createElement("h3");
  title.id = "report-title";
  title.textContent = `${state.detail.summary.name}: accessibility on ${new Date().toLocaleString()}`;
  const intro = document.createElement("p");
  intro.textContent = `For a stride of ${report.stride_m.toFixed(2)} m and a step height of ` +
    `${report.step_height_m.toFixed(2)} m, starting in the ${startRoom ? startRoom.label.replace(/_/g, " ") : "room " + report.start_room_id}` +
    ` (version ${report.version_id}):`;
  const table = document.createElement("table");
  table.className = "report-table";
  table.id = "report-rooms";
  table.innerHTML = "<thead><tr><th>Room</th><th>Floor</th><th>Reachable</th></tr></thead>";
  const body = document.createElement("tbody");
  for (const r of report.rooms || []) {
    const tr = document.createElement("tr");
    tr.dataset.room = r.room_id;
    tr.dataset.reachable = r.reachable ? "yes" : "no";
    tr.dataset.complete = r.complete ? "yes" : "no";
    const status = r.reachable ? (r.complete ? "yes" : "partly") : "no";
    const cells = [`${r.label.replace(/_/g, " ")} (${r.room_id})`, r.floor === 0 ? "ground" : String(r.floor)];
    for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.append(td); }
    const td = document.createElement("td");
    td.className = status === "yes" ? "yes" : status === "no" ? "no" : "partly";
    td.textContent = status === "partly" ? `partly (${r.reached_places} of ${r.walked_places} places)` : status;
    tr.append(td);
    body.append(tr);
  }
  table.append(body);
  const blocking = document.createElement("div");
  blocking.id = "report-blocking";
  const h = document.createElement("h3");
  h.textContent = "Blocking places";
  blocking.append(h);
  const list = document.createElement("ol");
  for (const [i, b] of (report.blocking || []).entries()) {
    const li = document.createElement("li");
    li.dataset.height = b.height_m;
    const room = state.rooms.find((r) => r.room_id === b.room_id);
    li.textContent = `${(b.height_m * 100).toFixed(0)} cm step in the ${room ? room.label.replace(/_/g, " ") : "room " + b.room_id}` +
      ` (${b.floor === 0 ? "ground floor" : "floor " + b.floor}), at (${b.x_m.toFixed(1)}, ${b.y_m.toFixed(1)}) m` +
      ` — marked ${i + 1} on the plan`;
    list.append(li);
  }
  if (!list.children.length) {
    const p = document.createElement("p");
    p.textContent = "None: nothing the walker got past stops this patient.";
    blocking.append(p);
  } else {
    blocking.append(list);
  }
  const note = document.createElement("p");
  note.className = "hint";
  note.textContent = "A room is reachable when the patient can walk onto at least a quarter of a square " +
    "metre of its own floor (the floor nearest to where the recording walked in it), over cells they " +
    "can step on, climbing only stairs whose steps are within their step height; \"partly\" when some " +
    "places the recording walked through in it stay out of reach. A stairwell's own floor is mostly " +
    "its stairs. Computed in " + report.compute_s.toFixed(2) + " s.";
  box.append(title, intro, table, blocking, note);
  await drawFloor();
}

function drawReportMarks(group) {
  const report = state.report;
  if (!report) return;
  // The start: where the recording first stood in the start room.
  const startRoom = state.rooms.find((r) => r.room_id === report.start_room_id);
  const ids = new Set((startRoom ? startRoom.keyframe_ids || [] : []).map(String));
  const first = (state.detail.keyframes || []).filter((k) => ids.has(k.id))
    .sort((a, b) => Number(a.session_id) - Number(b.session_id) || a.seq - b.seq)[0];
  if (first && (startRoom.floor || 0) === state.floor) {
    el("circle", { class: "start-marker", r: 0.15, cx: first.T_world_body.tx, cy: -first.T_world_body.ty }, group);
    const t = el("text", { class: "blocking-label", x: first.T_world_body.tx, y: -first.T_world_body.ty - 0.22, "text-anchor": "middle" }, group);
    t.textContent = "start";
  }
  for (const [i, b] of (report.blocking || []).entries()) {
    if (b.floor !== state.floor) continue;
    el("rect", {
      class: "blocking", x: b.min_x_m, y: -b.max_y_m, width: b.max_x_m - b.min_x_m,
      height: b.max_y_m - b.min_y_m, rx: 0.05, "data-blocking": i + 1,
    }, group);
    const t = el("text", { class: "blocking-label", x: b.x_m, y: -b.y_m - 0.1, "text-anchor": "middle" }, group);
    t.textContent = `${i + 1}: ${(b.height_m * 100).toFixed(0)} cm`;
  }
}

// ---- Wiring -----------------------------------------------------------------------------------

function selectTab(name) {
  for (const b of document.querySelectorAll(".tabs button")) {
    b.setAttribute("aria-selected", String(b.dataset.tab === name));
    b.setAttribute("aria-pressed", String(b.dataset.tab === name));
  }
  for (const t of document.querySelectorAll(".tab")) t.hidden = t.id !== "tab-" + name;
}

function setLayer(layer) {
  state.layer = layer;
  for (const b of document.querySelectorAll("[data-layer]")) {
    b.setAttribute("aria-pressed", String(b.dataset.layer === layer));
  }
}

// A link of the form /ui/#token=SECRET (printed by scripts/demo.sh) logs in at once. The
// fragment never reaches the server or its logs, and it is dropped from the address bar and
// the history before anything else runs.
function takeTokenFromLink() {
  const match = location.hash.match(/^#token=([A-Za-z0-9_-]+)$/);
  if (!match) return;
  state.token = match[1];
  sessionStorage.setItem("exo-token", state.token);
  history.replaceState(null, "", location.pathname + location.search + "#/");
}

window.addEventListener("DOMContentLoaded", () => {
  $("login-form").addEventListener("submit", (e) => {
    e.preventDefault();
    state.token = $("token").value.trim();
    sessionStorage.setItem("exo-token", state.token);
    $("token").value = "";
    showMessage("");
    route();
  });
  $("logout").addEventListener("click", () => logout(true));
  for (const b of document.querySelectorAll("[data-layer]")) {
    b.addEventListener("click", () => { setLayer(b.dataset.layer); drawFloor().catch(fail); });
  }
  for (const b of document.querySelectorAll(".tabs button")) {
    b.addEventListener("click", () => selectTab(b.dataset.tab));
  }
  $("show-trajectories").addEventListener("change", () => drawFloor().catch(fail));
  $("version").addEventListener("change", (e) => { location.hash = `#/homes/${state.mapId}/v/${e.target.value}`; });
  $("profile-form").addEventListener("submit", (e) => {
    e.preventDefault();
    const body = { stride_m: Number($("stride").value), step_height_m: Number($("step").value) };
    api(`/v1/maps/${state.mapId}/profile`, { method: "PUT", body }).then(async (profile) => {
      state.profile = profile;
      $("profile-status").textContent = `Saved by ${profile.updated_by}; traversability recomputed.`;
      setLayer("traversability");
      state.report = null;
      $("report").replaceChildren();
      await drawFloor();
    }).catch(fail);
  });
  $("report-form").addEventListener("submit", (e) => {
    e.preventDefault();
    computeReport().catch(fail);
  });
  $("print").addEventListener("click", () => window.print());
  window.addEventListener("hashchange", route);
  window.addEventListener("resize", updateScale);
  setLayer(state.layer);
  selectTab("patient");
  route();
});
