// How long the web viewer takes to open a home of ~1,000 keyframes on localhost (issue 10's
// target: under 2 s), in Debian's chromium: from clicking the home to the ground floor's
// terrain overlays drawn and its traversable area counted. "Cold" is a server just started (its
// rendered-terrain cache empty); "warm" is the same page reloaded. Also the accessibility report.
//
//   node bench/viewer_load.mjs EXOSENSE_BINARY [WORK_DIR] [KEYFRAME_DISTANCE_M]
//
// WORK_DIR keeps the simulated home (home-2floor, route 0 walked at 0.5 m/s with the RGB-D rig,
// mapped from ground truth with a keyframe every KEYFRAME_DISTANCE_M, default 0.07 m: about 1,150
// keyframes) between runs.
import { execFileSync, spawn } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { createRequire } from "node:module";
import { fileURLToPath } from "node:url";

const here = path.dirname(fileURLToPath(import.meta.url));
const require = createRequire(path.resolve(here, "../clients/web/package.json"));
const { chromium } = require("playwright-core");
const [binary, workArg, spacingArg] = process.argv.slice(2);
if (!binary) {
  console.error("usage: node bench/viewer_load.mjs EXOSENSE_BINARY [WORK_DIR] [KEYFRAME_DISTANCE_M]");
  process.exit(2);
}
const work = workArg || path.join(os.tmpdir(), "exo_viewer_bench");
const spacing = spacingArg || "0.07";
fs.mkdirSync(work, { recursive: true });
const run = (...args) => execFileSync(binary, args, { encoding: "utf8", stdio: ["ignore", "pipe", "inherit"] });
const sequence = path.join(work, "home-2floor");
const db = path.join(work, `viewer-${spacing}.db`);
if (!fs.existsSync(path.join(sequence, "manifest.json"))) {
  fs.rmSync(sequence, { recursive: true, force: true });
  console.error("simulating home-2floor ...");
  run("sim", "--scene", "home-2floor", "--rig", "rgbd", "--speed", "0.5", "--no-point-cloud", "--quiet", "--out", sequence);
}
if (!fs.existsSync(db)) {
  console.error(`mapping with a keyframe every ${spacing} m ...`);
  run("map", "--dataset", sequence, "--db", db, "--map", "home", "--poses", "groundtruth",
    "--keyframe-distance", spacing, "--quiet");
}
const token = run("token", "create", "--db", db, "--kind", "clinician", "--map", "home").trim().split("\n").pop();

async function startServer() {
  const portFile = path.join(work, "port");
  fs.rmSync(portFile, { force: true });
  const server = spawn(binary, ["serve", "--db", db, "--port", "0", "--port-file", portFile], { stdio: "ignore" });
  for (let i = 0; i < 400 && !(fs.existsSync(portFile) && fs.readFileSync(portFile, "utf8").trim()); ++i) {
    await new Promise((r) => setTimeout(r, 50));
  }
  return { server, base: `http://127.0.0.1:${Number(fs.readFileSync(portFile, "utf8"))}` };
}

const browser = await chromium.launch({ executablePath: process.env.EXO_CHROMIUM || "/usr/bin/chromium", args: ["--no-sandbox"] });
const results = { keyframes: 0, rooms: 0, cold_ms: [], warm_ms: [], report_cold_ms: [], report_warm_ms: [] };
const opened = (page) => page.waitForFunction(() => document.getElementById("floor-stats").dataset.traversableM2 !== undefined &&
  document.querySelectorAll("#terrain image").length > 0, null, { timeout: 60000 });
for (let round = 0; round < 3; ++round) {
  const { server, base } = await startServer();
  const page = await browser.newPage({ viewport: { width: 1366, height: 900 } });
  await page.goto(base + "/ui/");
  await page.fill("#token", token);
  await page.click("#login-form button[type=submit]");
  await page.waitForSelector("#homes a");
  let t = Date.now();
  await page.click("#homes a");
  await opened(page);
  results.cold_ms.push(Date.now() - t);
  const get = (url) => page.evaluate(async (u) => (await fetch(u, {
    headers: { Authorization: "Bearer " + sessionStorage.getItem("exo-token"), Accept: "application/json" },
  })).json(), url);
  results.keyframes = (await get("/v1/maps")).maps[0].keyframe_count;
  results.rooms = (await get("/v1/maps/1/rooms")).rooms.length;
  results.ground_floor_points = await page.locator("circle.kf").count();
  const report = async () => {
    await page.click(".tabs button[data-tab=report]");
    const t0 = Date.now();
    await page.click("#report-form button[type=submit]");
    await page.waitForSelector("#report-rooms tbody tr");
    return Date.now() - t0;
  };
  results.report_cold_ms.push(await report());
  t = Date.now();
  await page.reload();
  await opened(page);
  results.warm_ms.push(Date.now() - t);
  results.report_warm_ms.push(await report());
  await page.close();
  server.kill("SIGTERM");
  await new Promise((r) => server.once("exit", r));
}
await browser.close();
const median = (a) => [...a].sort((x, y) => x - y)[Math.floor(a.length / 2)];
console.log(JSON.stringify({ ...results, cold_median_ms: median(results.cold_ms), warm_median_ms: median(results.warm_ms) }));
