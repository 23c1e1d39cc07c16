// What the browser scripts share: Debian's Chromium launched by
// playwright-core (executablePath; WebGL in software, no GPU on CI), and a
// page of the viewer opened and streaming.
import { chromium } from "playwright-core";

export function launch() {
  return chromium.launch({
    executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
    args: ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
  });
}

/** A viewer page of `base` as `name` with `token`, once it has drawn 20 frames; page errors go to `failures`. */
export async function open(browser, base, token, name, failures) {
  const ctx = await browser.newContext({ viewport: { width: 1100, height: 760 } });
  const page = await ctx.newPage();
  page.on("pageerror", (e) => failures.push(`${name}: ${e.message}`));
  // Generous: on a 2-core machine each open page renders WebGL in software.
  await page.goto(`${base}/?token=${token}&name=${name}`, { timeout: 60000 });
  await page.waitForFunction(() => window.twill && window.twill.frames > 20, null, { timeout: 60000 });
  return page;
}
