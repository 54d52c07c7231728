// The person at the live view, in a real browser: Debian's headless
// Chromium driven by playwright-core. Loads the page at a phone's size,
// waits until the state reads "decided" and a video frame has been drawn,
// saves a screenshot, clicks Confirm, and waits for the page to show that
// the command went out. Prints one JSON line of what it saw; exits 1 on a
// time-out.
//
//   node scripts/browser/check.mjs http://127.0.0.1:8080/ shot.png [timeout_s]
import { chromium } from 'playwright-core';

const [url, shot, limit] = process.argv.slice(2);
const timeout = 1000 * Number(limit || 60);
const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
let out = { ok: false };
try {
  const page = await browser.newPage({ viewport: { width: 430, height: 560 } });
  await page.goto(url, { timeout });
  await page.waitForFunction(() => document.getElementById('state').textContent === 'decided', null, { timeout });
  // The video shows a frame: the <img> has a picture.
  await page.waitForFunction(() => document.getElementById('video').naturalWidth > 0, null, { timeout });
  const decision = await page.textContent('#decision');
  const enabled = await page.isEnabled('#confirm');
  await page.screenshot({ path: shot });
  await page.click('#confirm');
  await page.waitForFunction(
    () => ['confirmed', 'command-sent', 'ready'].includes(document.getElementById('state').textContent),
    null, { timeout });
  const after = await page.textContent('#state');
  const width = await page.evaluate(() => document.getElementById('video').naturalWidth);
  out = { ok: true, decision, confirm_enabled: enabled, after, video_width: width };
} catch (e) {
  out = { ok: false, error: String(e) };
} finally {
  await browser.close();
}
console.log(JSON.stringify(out));
process.exit(out.ok ? 0 : 1);
