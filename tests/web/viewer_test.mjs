// The clinician web viewer (issue 10) in a real headless browser (Debian's chromium, driven by
// playwright-core from clients/web/node_modules) against a real server with a simulated home:
// home-2floor walked once with the RGB-D rig and mapped from ground-truth poses, so that the
// accessibility report can be checked against the simulator's scene (doors, thresholds, stairs).
//
//   node viewer_test.mjs EXOSENSE_BINARY SOURCE_DIR ARTEFACT_DIR [WORK_DIR]
//
// Screenshots go to ARTEFACT_DIR. WORK_DIR (default: a new temporary folder) keeps the simulated
// home between runs when given: the simulation and mapping (~2 min) are skipped if it holds them.
import assert from "node:assert/strict";
import { execFileSync, spawn } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { createRequire } from "node:module";

const [binary, source, artefacts, workArg] = process.argv.slice(2);
if (!binary || !source || !artefacts) {
  console.error("usage: node viewer_test.mjs EXOSENSE_BINARY SOURCE_DIR ARTEFACT_DIR [WORK_DIR]");
  process.exit(2);
}
const require = createRequire(path.resolve(source, "clients/web/package.json"));
const { chromium } = require("playwright-core");
const CHROMIUM = process.env.EXO_CHROMIUM || "/usr/bin/chromium";

fs.mkdirSync(artefacts, { recursive: true });
const work = workArg || fs.mkdtempSync(path.join(os.tmpdir(), "exo_viewer_"));
fs.mkdirSync(work, { recursive: true });
const run = (...args) => execFileSync(binary, args, { encoding: "utf8", stdio: ["ignore", "pipe", "inherit"] });
const log = (...a) => console.log("[viewer_test]", ...a);

// ---- The simulated homes -----------------------------------------------------------------------
// All three built-in homes in one store: home-2floor first (map 1, the one browsed), then the two
// small ones whose reports are checked through the API.
const HOMES = ["home-2floor", "flat-small", "lab-stairs"];
const db = path.join(work, "viewer.db");
if (!fs.existsSync(path.join(work, "mapped"))) {
  fs.rmSync(db, { force: true });
  for (const home of HOMES) {
    const sequence = path.join(work, home);
    fs.rmSync(sequence, { recursive: true, force: true });
    log(`simulating ${home} (RGB-D rig) and mapping it from ground-truth poses ...`);
    run("sim", "--scene", home, "--rig", "rgbd", "--speed", "1.0", "--no-point-cloud", "--quiet",
      "--out", sequence);
    run("map", "--dataset", sequence, "--db", db, "--map", home, "--poses", "groundtruth", "--quiet");
  }
  fs.writeFileSync(path.join(work, "mapped"), "");
}
const sceneOf = (home) => JSON.parse(fs.readFileSync(path.join(work, home, "scene.json"), "utf8"));
const scene = sceneOf("home-2floor");
const newToken = (...flags) => run("token", "create", "--db", db, ...flags).trim().split("\n").pop();
const clinician = newToken("--kind", "clinician", "--map", "home-2floor", "--name", "dr-viewer");
const tokenId = (name) => {
  const line = run("token", "list", "--db", db).split("\n").reverse().find((l) => l.includes(name));
  return line.trim().split(/\s+/)[0];
};

// Ground truth from the scene: rooms joined by doors whose threshold is within h*; a stairwell
// counts as reached only when its stairs can be climbed (rise within h*), and only then do its
// doors on other floors lead on. Rooms are named by type and floor, as the mapped rooms are.
function groundTruthReachable(scene, startName, stepHeight) {
  const climbable = new Map();
  for (const r of scene.rooms) {
    const stairs = scene.stairs.filter((s) => s.floor === r.floor &&
      s.start_xy[0] >= r.min_xy[0] && s.start_xy[0] <= r.max_xy[0] &&
      s.start_xy[1] >= r.min_xy[1] && s.start_xy[1] <= r.max_xy[1]);
    if (stairs.length) climbable.set(r.name, stairs.every((s) => s.rise_m <= stepHeight));
  }
  const reached = new Set([startName]);
  const queue = [startName];
  while (queue.length) {
    const room = queue.shift();
    for (const d of scene.doors) {
      if (!d.rooms.includes(room) || (d.threshold_m || 0) > stepHeight) continue;
      const other = d.rooms[0] === room ? d.rooms[1] : d.rooms[0];
      if (reached.has(other) || climbable.get(other) === false) continue;
      reached.add(other);
      queue.push(other);
    }
  }
  return new Map(scene.rooms.map((r) => [`${r.type}/${r.floor}`, reached.has(r.name)]));
}

// ---- The server --------------------------------------------------------------------------------
function startServer() {
  const portFile = path.join(work, "port");
  fs.rmSync(portFile, { force: true });
  const server = spawn(binary, ["serve", "--db", db, "--port", "0", "--port-file", portFile],
    { stdio: ["ignore", "ignore", "inherit"] });
  return new Promise((resolve, reject) => {
    const started = Date.now();
    const poll = setInterval(() => {
      if (fs.existsSync(portFile) && fs.readFileSync(portFile, "utf8").trim()) {
        clearInterval(poll);
        resolve({ server, base: `http://127.0.0.1:${Number(fs.readFileSync(portFile, "utf8"))}` });
      } else if (Date.now() - started > 20000) {
        clearInterval(poll);
        reject(new Error("the server did not start"));
      }
    }, 50);
  });
}

const { server, base } = await startServer();
const admin = newToken("--kind", "admin", "--name", "viewer-test-admin");
const getJson = async (url, token = admin) => {
  const r = await fetch(base + url, { headers: { Authorization: "Bearer " + token, Accept: "application/json" } });
  assert.equal(r.status, 200, `${url}: ${r.status}`);
  return r.json();
};
const browser = await chromium.launch({ executablePath: CHROMIUM, args: ["--no-sandbox"] });
let failed = false;
try {
  // The two small homes through the API, against their scenes: flat-small's kitchen is behind a
  // 2 cm threshold; lab-stairs' platform is up four 16 cm steps, in the same room.
  const maps = (await getJson("/v1/maps")).maps;
  const mapId = (name) => maps.find((m) => m.name === name).id;
  for (const [home, start, steps] of [["flat-small", "living", [0.015, 0.1]], ["lab-stairs", "lab", [0.12, 0.25]]]) {
    const homeScene = sceneOf(home);
    const homeRooms = (await getJson(`/v1/maps/${mapId(home)}/rooms`)).rooms;
    for (const step of steps) {
      const report = await getJson(`/v1/maps/${mapId(home)}/accessibility?step=${step}`);
      const truth = groundTruthReachable(homeScene, start, step);
      for (const r of report.rooms) {
        const room = homeRooms.find((x) => x.room_id === r.room_id);
        assert.equal(Boolean(r.reachable), truth.get(`${room.label}/${room.floor || 0}`),
          `${home}, h* ${step}: ${room.label} reachable`);
      }
      // What stops the patient: the threshold or the first riser, measured within 1 cm / 3 cm.
      const blockers = (report.blocking || []).map((b) => b.height_m);
      const thresholds = homeScene.doors.map((d) => d.threshold_m || 0).filter((t) => t > step);
      const risers = homeScene.stairs.map((st) => st.rise_m).filter((r) => r > step);
      for (const t of thresholds) {
        assert.ok(blockers.some((b) => Math.abs(b - t) <= 0.01), `${home}, h* ${step}: a ${t} m threshold blocks (${blockers})`);
      }
      for (const r of risers) {
        assert.ok(blockers.some((b) => Math.abs(b - r) <= 0.03), `${home}, h* ${step}: ${r} m risers block (${blockers})`);
      }
      if (!thresholds.length && !risers.length) assert.deepEqual(blockers, [], `${home}, h* ${step}: nothing blocks`);
      if (home === "lab-stairs") {
        // One room: the platform's places are reached only by a patient who can climb.
        assert.equal(Boolean(report.rooms[0].complete), risers.length === 0, `lab-stairs, h* ${step}: complete`);
      }
      log(`${home}, h* ${step}: ${report.rooms.filter((r) => r.reachable).length} of ${report.rooms.length} rooms, ` +
        `blocking ${JSON.stringify(blockers.map((b) => Number(b.toFixed(3))))}`);
    }
  }

  const context = await browser.newContext({ viewport: { width: 1366, height: 900 } });
  const page = await context.newPage();
  const consoleErrors = [];
  page.on("console", (m) => { if (m.type() === "error") consoleErrors.push(m.text()); });
  page.on("pageerror", (e) => consoleErrors.push(String(e)));
  const shot = (name) => page.screenshot({ path: path.join(artefacts, name + ".png"), fullPage: true });
  const overlaysDrawn = async (count) => page.waitForFunction(
    (n) => document.querySelectorAll("#terrain image").length === n &&
      document.getElementById("plan").dataset.overlayMs !== undefined, count, { timeout: 30000 });

  // Log in: a wrong token is refused with a message that says what to do.
  await page.goto(base + "/ui/");
  await page.fill("#token", "exo_not-a-token");
  await page.click("#login-form button[type=submit]");
  await page.waitForSelector("#message:not([hidden])");
  assert.match(await page.textContent("#message"), /no longer valid/);
  await page.fill("#token", clinician);
  await page.click("#login-form button[type=submit]");
  await page.waitForSelector("#homes a");
  assert.equal(await page.locator("#homes a").count(), 1, "the clinician sees their one home");
  await shot("01-homes");

  // Open the home: ground floor, traversability for the default profile.
  const rooms = await (await fetch(base + "/v1/maps/1/rooms",
    { headers: { Authorization: "Bearer " + clinician, Accept: "application/json" } })).json();
  const onFloor = (f) => rooms.rooms.filter((r) => (r.floor || 0) === f && r.terrain);
  const opened = Date.now();
  await page.click("#homes a");
  await overlaysDrawn(onFloor(0).length);
  log(`home opened with ${onFloor(0).length} terrain overlays in ${Date.now() - opened} ms`);
  assert.equal(await page.locator("#floors button").count(), 2, "two floors");
  const labels = async () => (await page.locator("#labels text").allTextContents()).sort();
  assert.deepEqual(await labels(), ["corridor", "kitchen", "living room", "stairs"]);
  assert.ok(await page.locator("polyline.trajectory").count() >= 1, "the session's trajectory");
  assert.match(await page.textContent("#legend"), /Traversability/);
  assert.ok((await page.textContent("#scale-label")).endsWith(" m"), "a scale bar");
  await shot("02-ground-floor-traversability");

  // Switch floors.
  await page.click("#floors button[data-floor='1']");
  await overlaysDrawn(onFloor(1).length);
  assert.deepEqual(await labels(), ["bathroom", "bedroom", "corridor", "office"]);
  await page.click("[data-layer=elevation]");
  await overlaysDrawn(onFloor(1).length);
  assert.match(await page.textContent("#legend"), /Height/);
  await shot("03-upper-floor-elevation");
  await page.click("#floors button[data-floor='0']");
  await page.click("[data-layer=traversability]");
  await overlaysDrawn(onFloor(0).length);

  // The patient profile: a lower step height leaves less of the ground floor traversable (the
  // stairs' treads first). Saved on the server, which recomputes traversability.
  const traversableAfterSaving = async (step) => {
    await page.click(".tabs button[data-tab=patient]");
    await page.fill("#step", String(step));
    await page.fill("#stride", "0.2");
    await page.click("#profile-form button[type=submit]");
    await page.waitForFunction((s) => document.getElementById("floor-stats").textContent.includes(`h* ${s}`),
      step.toFixed(2), { timeout: 30000 });
    return Number(await page.getAttribute("#floor-stats", "data-traversable-m2"));
  };
  const high = await traversableAfterSaving(0.25);
  const low = await traversableAfterSaving(0.12);
  log(`ground floor traversable: ${high} m² at h* 0.25, ${low} m² at h* 0.12`);
  assert.ok(low < high - 1.0, `lower step height, less traversable (${low} vs ${high} m²)`);
  await shot("04-ground-floor-h012");
  const stored = await page.evaluate(async () => (await fetch("/v1/maps/1/profile", {
    headers: { Authorization: "Bearer " + sessionStorage.getItem("exo-token"), Accept: "application/json" },
  })).json());
  assert.equal(stored.step_height_m, 0.12, "the profile is stored on the server");

  // The accessibility report from the entrance (where the recording began: the living room),
  // against the scene's ground truth, for a patient who cannot climb the 20 cm stairs and one who
  // can.
  const reportMatches = async (step) => {
    await page.click(".tabs button[data-tab=report]");
    await page.click("#report-form button[type=submit]");
    await page.waitForSelector("#report-rooms tbody tr");
    const rows = await page.$$eval("#report-rooms tbody tr", (trs) => trs.map((tr) => ({
      room: Number(tr.dataset.room), reachable: tr.dataset.reachable === "yes",
    })));
    const truth = groundTruthReachable(scene, "living", step);
    assert.equal(rows.length, rooms.rooms.length);
    for (const row of rows) {
      const room = rooms.rooms.find((r) => r.room_id === row.room);
      const key = `${room.label}/${room.floor || 0}`;
      assert.ok(truth.has(key), `ground truth has a ${key}`);
      assert.equal(row.reachable, truth.get(key), `h* ${step}: ${key} reachable`);
    }
    return rows;
  };
  const rowsLow = await reportMatches(0.12);
  assert.equal(rowsLow.filter((r) => r.reachable).length, 3, "living room, kitchen, hall");
  const heights = await page.$$eval("#report-blocking li", (lis) => lis.map((li) => Number(li.dataset.height)));
  log("blocking places at h* 0.12:", heights);
  // The stairs' 20 cm risers (scene.json) stop this patient; measured within 3 cm.
  assert.ok(heights.some((h) => Math.abs(h - scene.stairs[0].rise_m) <= 0.03), "the stairs block");
  assert.ok(await page.locator("#marks rect.blocking").count() >= 1, "marked on the plan");
  assert.equal(await page.locator("#marks circle.start-marker").count(), 1, "the start is marked");
  assert.match(await page.textContent("#report-title"), /^home-2floor: accessibility on /);
  await shot("05-report-h012");
  await page.emulateMedia({ media: "print" });
  await page.screenshot({ path: path.join(artefacts, "06-report-printed.png"), fullPage: true });
  await page.emulateMedia({ media: "screen" });
  await traversableAfterSaving(0.25);
  const rowsHigh = await reportMatches(0.25);
  assert.equal(rowsHigh.filter((r) => r.reachable).length, rooms.rooms.length, "every room");
  await shot("07-report-h025");

  // A keyframe's photo on click.
  await page.locator("circle.kf").nth(5).dispatchEvent("click");
  await page.waitForFunction(() => {
    const img = document.getElementById("photo");
    return !img.hidden && img.complete && img.naturalWidth > 0;
  });
  assert.match(await page.textContent("#photo-caption"), /Keyframe \d+ of session 1/);
  await shot("08-photo");

  // A label correction makes a new version, shown in the history.
  await page.click(".tabs button[data-tab=rooms]");
  const living = rooms.rooms.find((r) => r.label === "living_room");
  await page.fill(`#label-${living.room_id}`, "lounge");
  await page.click(`#label-${living.room_id} + button`);
  await page.waitForFunction(() => document.getElementById("version").options.length === 2);
  await overlaysDrawn(onFloor(0).length);
  assert.ok((await labels()).includes("lounge"));
  await page.click(".tabs button[data-tab=versions]");
  await page.waitForFunction(() => document.querySelector("#timeline li .changes[data-version]")
    .textContent.includes("relabelled"));
  assert.match(await page.textContent("#timeline"), /relabelled living_room → lounge/);
  await shot("09-history");

  // A tablet (portrait): the panel goes under the plan; nothing wider than the screen.
  await page.setViewportSize({ width: 820, height: 1180 });
  await page.reload();
  await overlaysDrawn(onFloor(0).length);
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  assert.ok(overflow <= 0, `no sideways scrolling on a tablet (${overflow} px too wide)`);
  await shot("10-tablet");

  // The token is revoked: the next request says so and asks for a new one.
  run("token", "revoke", "--db", db, "--id", tokenId("dr-viewer"));
  await page.click("#floors button[data-floor='1']");
  await page.waitForSelector("#login-page:not([hidden])");
  assert.match(await page.textContent("#message"), /no longer valid.*revoked/);
  await shot("11-token-revoked");

  // A link with the token in its fragment (scripts/demo.sh prints one) logs in, and the token
  // leaves the address bar at once.
  await page.goto(base + "/ui/#token=" + newToken("--kind", "clinician", "--map", "home-2floor", "--name", "dr-two"));
  await page.waitForSelector("#homes a");
  assert.ok(!page.url().includes("token="), `the token is gone from the address bar (${page.url()})`);

  // The server goes away: the viewer says it cannot reach it.
  await page.click("#homes a");
  await overlaysDrawn(onFloor(0).length);
  server.kill("SIGTERM");
  await new Promise((resolve) => server.once("exit", resolve));
  await page.click("#floors button[data-floor='1']");
  await page.waitForSelector("#message:not([hidden])");
  assert.match(await page.textContent("#message"), /Cannot reach the map server/);
  await shot("12-server-unreachable");

  assert.deepEqual(consoleErrors.filter((e) => !/Failed to load resource|ERR_CONNECTION_REFUSED|401/.test(e)), [],
    "no script errors");
  log("all viewer flows passed; screenshots in", artefacts);
} catch (e) {
  failed = true;
  console.error(e);
} finally {
  await browser.close();
  if (server.exitCode === null) server.kill("SIGTERM");
  if (!workArg) fs.rmSync(work, { recursive: true, force: true });
}
process.exit(failed ? 1 : 0);
