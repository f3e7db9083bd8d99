// The dashboard in a real browser: Debian's Chromium, driven by playwright-core over
// the DevTools protocol (never a browser of playwright's own). scripts/browser-test.sh
// starts `ripley serve` on the demo scenario and sets the environment:
//   RIPLEY_URL         the server's base URL (http://127.0.0.1:PORT)
//   CHROMIUM           the browser binary (default /usr/bin/chromium)
//   SCREENSHOT         where to save the screenshot (default docs/dashboard.png)
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { mkdtempSync, rmSync, mkdirSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { chromium } from "playwright-core";

const BASE = process.env.RIPLEY_URL ?? "http://127.0.0.1:8080";
const CHROMIUM = process.env.CHROMIUM ?? "/usr/bin/chromium";
const SCREENSHOT = process.env.SCREENSHOT ?? "docs/dashboard.png";
const QUESTION = "when did my hand touch the green one";
// The demo's touch starts 3.5 s in; a loaded CI machine renders slower than real time.
const TOUCH_TIMEOUT_MS = 60_000;
const FRAME_TIMEOUT_MS = 30_000;
const ANSWER_TIMEOUT_MS = 15_000;

let browser, page, profile;

// Chromium logs every 404 as a console error, and a camera answers 404 until its first
// frame; a build without the opencv feature answers live calibration's POSTs 501, as
// designed. Script errors still count.
function expectedNetworkNotice(message) {
  const text = message.text();
  if (/^Failed to load resource: the server responded with a status of 404/.test(text)) return true;
  return /status of 501/.test(text) && /\/v1\/calibration\/live$/.test(message.location().url ?? "");
}
const consoleErrors = [];

before(async () => {
  profile = mkdtempSync(join(tmpdir(), "ripley-chromium-"));
  // A new, empty profile directory each run.
  browser = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1600, height: 1000 },
    // The machine's network is closed: no background connections, no updates.
    args: [
      "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync",
    ],
  });
  page = browser.pages()[0] ?? await browser.newPage();
  page.on("console", (m) => {
    if (m.type() === "error" && !expectedNetworkNotice(m)) consoleErrors.push(m.text());
  });
  page.on("pageerror", (e) => consoleErrors.push(String(e)));
  await page.goto(`${BASE}/`, { waitUntil: "load" });
});

after(async () => {
  await browser?.close();
  if (profile) rmSync(profile, { recursive: true, force: true });
});

test("both camera views show a live frame with overlays", async () => {
  for (const cam of ["left", "right"]) {
    await page.waitForFunction(
      (c) => document.querySelector(`#camera-${c}`).dataset.seq !== "",
      cam, { timeout: FRAME_TIMEOUT_MS });
    const meta = await page.textContent(`#camera-${cam}-meta`);
    assert.match(meta, /^#\d+ · t [\d.]+ s · 720×480 · \d+ hand, \d+ object regions/);
    // The canvas holds the camera image: not a blank or single-colour canvas.
    const distinct = await page.$eval(`#camera-${cam} canvas`, (c) => {
      const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
      const seen = new Set();
      for (let i = 0; i < d.length; i += 4 * 97) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
      return seen.size;
    });
    assert.ok(distinct > 50, `camera ${cam} canvas has only ${distinct} colours`);
  }
  const first = Number(await page.getAttribute("#camera-left", "data-seq"));
  await page.waitForFunction(
    (s) => Number(document.querySelector("#camera-left").dataset.seq) !== s,
    first, { timeout: FRAME_TIMEOUT_MS });
});

test("the top view draws the situation model's objects", async () => {
  await page.waitForFunction(
    () => Number(document.querySelector("#top-view").dataset.objects) >= 4,
    null, { timeout: FRAME_TIMEOUT_MS });
  const summary = await page.textContent("#moment-summary");
  assert.match(summary, /^\d+ objects \(\d+ occluded\), \d+ hands$/);
  const stages = await page.$$eval("#stats tbody tr", (rows) => rows.length);
  assert.ok(stages >= 1, "no stage figures shown");
});

test("the shapes panel draws the objects' voxel models", async () => {
  await page.waitForFunction(
    () => Number(document.querySelector("#shape-view").dataset.models) >= 1,
    null, { timeout: FRAME_TIMEOUT_MS });
});

test("a touch event reaches the timeline", async () => {
  await page.waitForSelector('#events tr[data-kind="touch_start"]', { timeout: TOUCH_TIMEOUT_MS });
  const row = await page.textContent('#events tr[data-kind="touch_start"]');
  assert.match(row, /green/);
  const source = await page.getAttribute("#event-source", "data-state");
  assert.equal(source, "live", "events should come over the WebSocket");
});

test("a question in the box is answered", async () => {
  await page.fill("#ask-input", QUESTION);
  await page.click("#ask-button");
  await page.waitForFunction(
    () => ["answered", "error"].includes(document.querySelector("#answer").dataset.state),
    null, { timeout: ANSWER_TIMEOUT_MS });
  const state = await page.getAttribute("#answer", "data-state");
  const answer = await page.textContent("#answer");
  assert.equal(state, "answered", `the ask failed: ${answer}`);
  assert.match(answer, /touch/i);
  assert.match(answer, /green/i);
  // The touch is on the timeline already: the answer must find it, not "I don't remember".
  assert.doesNotMatch(answer, /don't remember|do you mean/i);
  assert.match(answer, /ago|at \d|just now/i);
});

test("the page logs no errors, and a screenshot is saved", async () => {
  assert.deepEqual(consoleErrors, []);
  // A picture worth keeping shows the hand over the table.
  await page.waitForFunction(
    () => Number(document.querySelector("#top-view").dataset.hands) >= 1,
    null, { timeout: TOUCH_TIMEOUT_MS });
  await page.waitForTimeout(2 * 1000);
  mkdirSync(dirname(SCREENSHOT), { recursive: true });
  await page.screenshot({ path: SCREENSHOT, fullPage: true });
});

test("the rig line and the calibrate panel say what this build has", async () => {
  await page.waitForFunction(() => document.querySelector("#rig-origin").textContent !== "–",
    null, { timeout: ANSWER_TIMEOUT_MS });
  // serve-under-test.sh runs the shipped config: no calibration file.
  assert.equal(await page.textContent("#rig-origin"), "ideal rig from [rig]");
  const live = await (await fetch(`${BASE}/v1/calibration/live`)).json();
  await page.waitForFunction((want) => document.querySelector("#calibrate-panel").dataset.available === want,
    String(live.available), { timeout: ANSWER_TIMEOUT_MS });
  if (!live.available) {
    // The panel says how to get live calibration, and start gets the server's 501 saying so.
    const says = /^live calibration needs the opencv feature, .*cargo build --features opencv$/;
    assert.match(await page.textContent("#calibrate-result"), says);
    await page.evaluate(() => { document.querySelector("#calibrate-result").textContent = ""; });
    await page.click("#calibrate-start");
    await page.waitForFunction(() => document.querySelector("#calibrate-result").textContent !== "",
      null, { timeout: ANSWER_TIMEOUT_MS });
    assert.equal(await page.getAttribute("#calibrate-result", "data-state"), "error");
    assert.match(await page.textContent("#calibrate-result"), says);
  } else {
    // Start collecting (the demo shows no board), see the bars, stop.
    await page.click("#calibrate-start");
    await page.waitForFunction(() => document.querySelector("#calibrate-panel").dataset.state === "collecting",
      null, { timeout: ANSWER_TIMEOUT_MS });
    assert.equal(await page.$$eval("#calibrate-coverage tr", (rows) => rows.length), 4);
    await page.click("#calibrate-stop");
    await page.waitForFunction(() => document.querySelector("#calibrate-panel").dataset.state === "stopped",
      null, { timeout: ANSWER_TIMEOUT_MS });
  }
  assert.deepEqual(consoleErrors, []);
});

// Last, because it swaps a live model: the objects model of the right eye, so the
// hand (and its events) are untouched; not saved.
test("the train panel samples, retrains and shows the ROC", async () => {
  await page.selectOption("#train-camera", "right");
  await page.selectOption("#train-class", "objects");
  await page.click("#train-reset");
  await page.waitForFunction(() => document.querySelector("#train-panel").dataset.foreground === "0",
    null, { timeout: ANSWER_TIMEOUT_MS });
  await page.click("#train-fg");
  await page.waitForFunction(() => document.querySelector("#train-panel").dataset.foreground === "1",
    null, { timeout: ANSWER_TIMEOUT_MS });
  await page.click("#train-bg");
  await page.waitForFunction(() => document.querySelector("#train-panel").dataset.background === "1",
    null, { timeout: ANSWER_TIMEOUT_MS });
  await page.click("#train-retrain");
  await page.waitForFunction(
    () => ["done", "error"].includes(document.querySelector("#train-result").dataset.state),
    null, { timeout: ANSWER_TIMEOUT_MS });
  const result = await page.textContent("#train-result");
  assert.equal(await page.getAttribute("#train-result", "data-state"), "done", result);
  assert.match(result, /^in use: smoothing \d+, p\(fg\) [\d.]+ · TPR [\d.]+ FPR [\d.]+ F1 [\d.]+/);
  await page.waitForFunction(() => document.querySelector("#train-roc").dataset.loaded === "1",
    null, { timeout: ANSWER_TIMEOUT_MS });
  const size = await page.$eval("#train-roc", (img) => [img.naturalWidth, img.naturalHeight]);
  assert.deepEqual(size, [960, 680]);
  assert.deepEqual(consoleErrors, []);
});
