// Browser test of the kneesim UI in Firefox: Debian's firefox-esr, headless, driven by
// puppeteer-core over WebDriver BiDi (from assets/web/node_modules; .ci/install-web.sh installs
// both; no browser is downloaded). The same steps as the Chromium test (common.mjs): page loads
// without console errors, parameter panel from /api/parameters, prosthesis mass changed and run,
// summary and plots change, MJPEG frames arrive, sweep, batch job, screenshot, request log, SIGTERM.
//
//   node tests/browser/firefox.test.mjs --exe build/app/kneesim [--out DIR] [--engine simbody|closed_form] [--ui DIR] [--firefox PATH]
import { existsSync } from 'node:fs';

import { arg, puppeteerDriver, requireWeb, runBrowserTest } from './common.mjs';

const firefoxPath = arg('--firefox', '/usr/bin/firefox-esr');
let puppeteer;
try {
  puppeteer = requireWeb('puppeteer-core');
} catch (e) {
  console.error('puppeteer-core is not installed in assets/web: run .ci/install-web.sh (npm ci in assets/web)');
  process.exit(1);
}
if (!existsSync(firefoxPath)) {
  console.error(`no Firefox at ${firefoxPath}: run .ci/install-web.sh (installs Debian's firefox-esr) or pass --firefox PATH`);
  process.exit(1);
}

await runBrowserTest({
  name: 'firefox',
  usage: 'node firefox.test.mjs --exe PATH/TO/kneesim [--out DIR] [--engine simbody|closed_form] [--ui DIR] [--firefox PATH]',
  launch: async () => {
    const browser = await puppeteer.launch({
      browser: 'firefox',
      executablePath: firefoxPath,
      headless: true,
      defaultViewport: { width: 1400, height: 1250 },
      // Nothing to fetch from outside: no updates, telemetry or remote settings.
      extraPrefsFirefox: {
        'app.update.enabled': false,
        'datareporting.policy.dataSubmissionEnabled': false,
        'toolkit.telemetry.enabled': false,
        'browser.safebrowsing.malware.enabled': false,
        'browser.safebrowsing.phishing.enabled': false,
        'network.captive-portal-service.enabled': false,
      },
    });
    const page = await browser.newPage();
    return {
      version: await browser.version(),
      driver: puppeteerDriver(page),
      close: () => browser.close(),
    };
  },
});
