// Browser test of the kneesim UI in Chromium: Debian's chromium, headless, driven by playwright-core
// (from assets/web/node_modules, installed by .ci/install-web.sh). Starts `kneesim serve` on a free
// port, loads the page, changes the prosthesis mass, runs, checks that the plots and the summary
// changed and that MJPEG frames arrive, runs a what-if sweep and a batch job, saves a screenshot,
// checks the server's request log, stops the server with SIGTERM and checks it exits cleanly
// (the steps are in common.mjs, shared with firefox.test.mjs).
//
//   node tests/browser/ui.test.mjs --exe build/app/kneesim [--out DIR] [--engine simbody|closed_form] [--ui DIR] [--chromium PATH]
import { mkdtempSync, rmSync } from 'node:fs';
import os from 'node:os';
import path from 'node:path';

import { arg, playwrightDriver, requireWeb, runBrowserTest } from './common.mjs';

const chromiumPath = arg('--chromium', '/usr/bin/chromium');
let chromium;
try {
  ({ chromium } = requireWeb('playwright-core'));
} catch (e) {
  console.error('playwright-core is not installed in assets/web: run .ci/install-web.sh (npm ci in assets/web)');
  process.exit(1);
}

await runBrowserTest({
  name: 'ui',
  usage: 'node ui.test.mjs --exe PATH/TO/kneesim [--out DIR] [--engine simbody|closed_form] [--ui DIR] [--chromium PATH]',
  launch: async () => {
    const profile = mkdtempSync(path.join(os.tmpdir(), 'kneesim-chromium-'));
    const context = await chromium.launchPersistentContext(profile, {
      executablePath: chromiumPath,
      headless: true,
      viewport: { width: 1400, height: 1250 },
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update',
             '--disable-sync', '--no-first-run'],
    });
    const page = context.pages()[0] || (await context.newPage());
    return {
      version: `chromium ${context.browser() ? context.browser().version() : ''}`.trim(),
      driver: playwrightDriver(page),
      close: async () => {
        await context.close();
        rmSync(profile, { recursive: true, force: true });
      },
    };
  },
});
