// Opens an MCAP in a Lichtblick web build with the project's layout, plays it from a start time
// for a while, pauses and takes a screenshot (examples/foxglove/screenshot/README.md).
//
//   node screenshot.js URL OUT.png LOAD_MS PLAY_MS
const puppeteer = require("puppeteer-core");
const [,, url, out, loadMs, playMs] = process.argv;
(async () => {
  const browser = await puppeteer.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--window-size=1600,900"],
  });
  const page = await browser.newPage();
  const alerts = new Set();
  page.on("console", async (m) => {
    if (m.type() !== "error" && m.type() !== "warn" && m.type() !== "warning") return;
    const a = JSON.stringify(await Promise.all(m.args().map((x) => x.jsonValue().catch(() => "?")))).slice(0, 300);
    if (!alerts.has(a)) { alerts.add(a); console.log("console error", a); }
  });
  page.on("pageerror", (e) => console.log("pageerror", String(e).slice(0, 300)));
  await page.setViewport({ width: 1600, height: 900 });
  await page.goto(url, { waitUntil: "networkidle2", timeout: 120000 });
  await new Promise((r) => setTimeout(r, Number(loadMs)));
  await page.mouse.click(304, 58);
  await page.keyboard.press("Space");
  await new Promise((r) => setTimeout(r, Number(playMs)));
  await page.keyboard.press("Space");
  await new Promise((r) => setTimeout(r, 3000));
  await page.screenshot({ path: out });
  await browser.close();
})();
