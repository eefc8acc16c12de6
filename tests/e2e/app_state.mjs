// End-to-end checks that the app shows what is true (issue 13, second half), run from
// tests/e2e/app.test.mjs with its harness: after a cancel, progress rows in stage order,
// number fields refused in the core's words, too_large in the app, a fragmented core in
// amber, the open elephant refused, a 390 px wide screen, and main-thread tasks after a
// ~700k-hex run. Each check names the defect it would catch.
import { chromium } from 'playwright-core';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const STAGE_ORDER = ['read', 'features', 'grid', 'core', 'matched', 'final', 'views'];

/** Binary STL of the box [lo, hi] (12 outward triangles). */
export function boxStl(lo, hi) {
  const v = [...Array(8).keys()].map((c) => [c & 1 ? hi[0] : lo[0], c & 2 ? hi[1] : lo[1], c & 4 ? hi[2] : lo[2]]);
  const quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [1, 3, 7, 5], [0, 4, 6, 2]];
  const tris = quads.flatMap((q) => [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]);
  const buf = Buffer.alloc(84 + 50 * tris.length);
  buf.writeUInt32LE(tris.length, 80);
  tris.forEach((t, i) => t.forEach((c, k) => v[c].forEach((x, a) => buf.writeFloatLE(x, 84 + 50 * i + 12 + 12 * k + 4 * a))));
  return buf;
}

/**
 * @param {object} h harness: {test, check, page(), baseUrl(), shot, status, waitSettled, runs,
 *   meshFile, dropFile, waitViews, CLI, SHARED, SHOTS, MODEL, BIG_MODEL, MESH_TIMEOUT, parseVtk}
 */
export async function runAppStateTests(h) {
  const { test, check } = h;
  const page = () => h.page();
  const rowClasses = () => page().evaluate(() => Object.fromEntries([...document.querySelectorAll('#progress .stage-row')]
    .map((r) => [r.dataset.stage, r.className])));
  const drawnOrder = () => page().evaluate(() => [...document.querySelectorAll('#progress .stage-row')].map((r) => r.dataset.stage));
  const inOrder = (rows) => rows.every((s, i) => i === 0 || STAGE_ORDER.indexOf(rows[i - 1]) < STAGE_ORDER.indexOf(s));

  await test('state_after_cancel_is_true', async () => {
    let st = await h.meshFile(h.MODEL);
    check(st === 'done', `first model: '${st}'`);
    const n = await h.runs();
    await page().getByTestId('file-input').setInputFiles(h.BIG_MODEL);
    // Cancel while the core is inside a stage (not before it started, not after it ended).
    await page().waitForSelector('#progress .stage-row.running[data-stage=grid], #progress .stage-row.running[data-stage=core]', { timeout: 60000 });
    await page().click('#cancel');
    st = await h.waitSettled(n);
    check(st === 'cancelled', `cancel was not exercised: status '${st}'`);
    const big = path.basename(h.BIG_MODEL);
    const name = await page().locator('#model-name').textContent();
    check(name === big, `after the cancel the page names '${name}', not the file being meshed (${big})`);
    const hexes = await page().getByTestId('hex-count').textContent();
    check(hexes === '—', `the previous model's hex count ${hexes} is shown under ${big}`);
    check(await page().evaluate(() => window.__hexmesh.last === null), 'hooks still hold the previous result');
    const enabled = await page().evaluate(() => [...document.querySelectorAll('#export-buttons button')].filter((b) => !b.disabled).map((b) => b.textContent));
    check(enabled.length === 0, `exports offered with no mesh shown: ${enabled.join(', ')}`);
    check((await page().locator('#report-view').textContent()) === '', 'the report panel still shows the previous report');
    const rows = await rowClasses();
    check(/finished/.test(rows.read || ''), `read row after a cancel: '${rows.read}' (it had finished)`);
    check(!Object.entries(rows).some(([s, c]) => s !== 'grid' && s !== 'core' && /failed/.test(c)), `rows marked failed: ${JSON.stringify(rows)}`);
    check(inOrder(await drawnOrder()), `rows not in stage order: ${(await drawnOrder()).join(', ')}`);
    // A run after the cancel: exports and the report are the shown model's.
    st = await h.meshFile(h.MODEL);
    check(st === 'done', `after the cancel: '${st}'`);
    const shown = Number(await page().getByTestId('hex-count').textContent());
    const [dl] = await Promise.all([page().waitForEvent('download', { timeout: 60000 }),
      page().locator('#export-buttons button[data-format=vtk]').click()]);
    const vtk = h.parseVtk(fs.readFileSync(await dl.path()));
    check(vtk.cells === shown, `exported ${vtk.cells} hexes, the page shows ${shown}`);
    const [rd] = await Promise.all([page().waitForEvent('download', { timeout: 60000 }), page().click('#export-report')]);
    const report = JSON.parse(fs.readFileSync(await rd.path(), 'utf8'));
    check(report.input.name === path.basename(h.MODEL) && report.mesh.hexes === shown,
      `report download is ${report.input.name} with ${report.mesh.hexes} hexes, the page shows ${path.basename(h.MODEL)} with ${shown}`);
    check(rd.suggestedFilename().startsWith(path.basename(h.MODEL, '.stl')), `report saved as ${rd.suggestedFilename()}`);
  });

  await test('progress_rows_in_stage_order', async () => {
    const order = await drawnOrder();
    check(order[0] === 'read' && inOrder(order), `rows drawn as ${order.join(', ')}`);
    const rows = await rowClasses();
    check(/finished/.test(rows.views || ''), `no finished "views" step after the run: ${rows.views}`);
    for (const s of ['read', 'features', 'grid', 'core']) check(/finished/.test(rows[s] || ''), `${s}: '${rows[s]}'`);
  });

  await test('number_fields_refuse_text_like_the_core', async () => {
    await page().locator('#params-card summary').click();
    for (const [field, text] of [['max-cells', 'abc'], ['max-cells', '1e'], ['alpha', '--5'], ['max-cells', '0'], ['max-level', '2.5']]) {
      const core = spawnSync(h.CLI, [h.MODEL, '-o', path.join(os.tmpdir(), 'x.vtk'), `--${field}`, text], { encoding: 'utf8' });
      check(core.status === 2, `core accepted --${field} ${text}`);
      const coreWords = core.stderr.trim().replace(/^hexmesh: error: /, '');
      const input = page().locator(`#opt-${field}`);
      const orig = await input.inputValue();
      await input.fill(text);
      const valid = await input.evaluate((el) => el.checkValidity());
      const shown = await input.evaluate((el) => el.closest('.param').querySelector('.param-error').textContent);
      check(!valid, `'${text}' in ${field} is accepted by the form`);
      check(shown === coreWords, `${field} '${text}': form says "${shown}", the core says "${coreWords}"`);
      const n = await h.runs();
      await page().click('#remesh');
      const st = await h.waitSettled(n);
      check(st === `error: ${coreWords}`, `re-mesh with ${field}='${text}': status '${st}'`);
      await input.fill(orig);
    }
    await page().locator('#params-card summary').click();
  });

  await test('too_large_in_the_app_then_usable', async () => {
    await page().locator('#params-card summary').click();
    await page().fill('#opt-max-level', '4');
    await page().fill('#opt-max-cells', '1000000000');
    let n = await h.runs();
    const t0 = Date.now();
    await page().click('#remesh');
    let st = await h.waitSettled(n);
    check(/^error: this run may need about [\d.]+ GB/.test(st), `status '${st}'`);
    check(/“max-(level|cells)” \(Parameters\)/.test(st) && !/--max-/.test(st), `advice does not name the form's fields: '${st}'`);
    check(Date.now() - t0 < 60000, `too_large took ${(Date.now() - t0) / 1000} s`);
    console.log(`     ${st}`);
    await page().click('#params-reset');
    n = await h.runs();
    await page().click('#remesh');
    st = await h.waitSettled(n);
    check(st === 'done', `after too_large, defaults: '${st}'`);
    await page().locator('#params-card summary').click();
  });

  await test('fragmented_core_is_amber_and_open_elephant_refused', async () => {
    let st = await h.meshFile(path.join(h.SHARED, 'corpus/public/mech_test.stl'));
    check(/^done — core_fragmented/.test(st), `thin model at the defaults: '${st}'`);
    const kind = await page().getByTestId('status').getAttribute('class');
    check(/\bwarn\b/.test(kind) && !/\bok\b/.test(kind), `status class '${kind}' (not amber)`);
    const w = page().locator('#warnings li.serious[data-code=core_fragmented]');
    check(await w.count() === 1, 'no highlighted core_fragmented warning');
    const text = await w.textContent();
    check(/“max-level” \(Parameters\)/.test(text), `the warning gives no advice in the form's words: ${text}`);
    const colour = await w.evaluate((el) => getComputedStyle(el).color);
    check(colour === 'rgb(243, 200, 114)', `warning colour ${colour} is not amber`);
    await h.shot('fragmented_warning');
    st = await h.meshFile(path.join(h.SHARED, 'corpus/bad/open_holes_elephant.stl'));
    check(/^error: .*open_holes_elephant\.stl: the surface is open .*Close the holes/.test(st), `open elephant: '${st}'`);
    check(await page().getByTestId('hex-count').textContent() === '—', 'a mesh is shown for the refused elephant');
  });

  await test('narrow_screen_390px', async () => {
    const p = await h.context().newPage();
    try {
      await p.setViewportSize({ width: 390, height: 844 });
      await p.goto(new URL('web/', h.baseUrl()).href);
      await p.waitForFunction(() => window.__hexmesh && /^(done|error)/.test(window.__hexmesh.status), null, { timeout: h.MESH_TIMEOUT });
      await p.waitForFunction(() => !window.__hexmesh.viewerBusy(), null, { timeout: 60000 });
      const vp = await p.locator('#viewport').boundingBox(), panel = await p.locator('#panel').boundingBox();
      check(vp.width >= 380 && vp.height >= 250, `3D view is ${vp.width} x ${vp.height} px at 390 px wide`);
      check(panel.y >= vp.y + vp.height - 1 && panel.width >= 380, `panel at y ${panel.y} (view ends at ${vp.y + vp.height}), ${panel.width} px wide`);
      await p.screenshot({ path: path.join(h.SHOTS, 'narrow_390.png') });
      await p.screenshot({ path: path.join(h.SHOTS, 'narrow_390_full.png'), fullPage: true });
      // Keyboard focus shows a ring.
      let ring = null;
      for (let i = 0; i < 40 && !ring; i++) {
        await p.keyboard.press('Tab');
        ring = await p.evaluate(() => {
          const el = document.activeElement;
          if (!el || el.tagName !== 'BUTTON') return null;
          const cs = getComputedStyle(el);
          return { id: el.id || el.textContent, style: cs.outlineStyle, width: parseFloat(cs.outlineWidth) };
        });
      }
      check(ring, 'Tab never reached a button');
      check(ring.style !== 'none' && ring.width >= 2, `focused button ${ring.id}: outline ${ring.style} ${ring.width}px`);
      // The report, in the page.
      await p.locator('#report-card summary').click();
      const rep = JSON.parse(await p.getByTestId('report-view').textContent());
      check(rep.status === 'ok' && rep.mesh && rep.mesh.hexes === Number(await p.getByTestId('hex-count').textContent()),
        'report panel does not show the run shown');
      check(await p.getByTestId('report-view').isVisible(), 'report panel not visible when opened');
      // Long warnings are readable whole: nothing is cut or overflows.
      const cut = await p.evaluate(() => [...document.querySelectorAll('#warnings li')].filter((li) => {
        const cs = getComputedStyle(li);
        return li.scrollWidth > li.clientWidth + 1 || cs.textOverflow === 'ellipsis' || cs.whiteSpace === 'nowrap';
      }).length);
      check(cut === 0, `${cut} warnings are cut`);
    } finally {
      await p.close();
    }
  });

  // Own browser with GPU compositing, as long_tasks_while_meshing: the views of a ~700k-hex
  // core (a 10 x 10 x 1 plate in cells of 0.05) are built, transferred and uploaded while
  // every main-thread task stays under 100 ms.
  await test('main_thread_after_700k_hex_run', async () => {
    const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'hexmesh-plate-'));
    const plate = path.join(dir, 'plate.stl');
    fs.writeFileSync(plate, boxStl([0, 0, 0], [10, 10, 1]));
    const browser = await chromium.launch({
      executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true,
      args: ['--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking',
        '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
    });
    try {
      const p = await browser.newPage({ viewport: { width: 1440, height: 900 } });
      await p.goto(new URL('web/?model=none', h.baseUrl()).href);
      await p.waitForFunction(() => window.__hexmesh && window.__hexmesh.ready, null, { timeout: 60000 });
      await p.locator('#params-card summary').click();
      await p.fill('#opt-size', '0.05');
      await p.fill('#opt-max-level', '0');
      await p.evaluate(() => { window.__hexmesh.longTasks.length = 0; });
      const t0 = Date.now();
      await p.getByTestId('file-input').setInputFiles(plate);
      await p.waitForFunction(() => window.__hexmesh.runs > 0 && /^(done|error|cancelled)/.test(window.__hexmesh.status),
        null, { timeout: h.MESH_TIMEOUT * 2, polling: 200 });
      const st = await p.getByTestId('status').textContent();
      check(/^done/.test(st), `plate: status '${st}'`);
      await p.waitForFunction(() => !window.__hexmesh.viewerBusy(), null, { timeout: 120000 });
      await p.waitForTimeout(1500);
      const info = await p.evaluate(() => ({ tasks: window.__hexmesh.longTasks, last: window.__hexmesh.last, timing: window.__hexmesh.timing, shownAt: window.__hexmesh.shownAt }));
      const after = info.tasks.filter((t) => t.phase !== 'meshing');
      const worst = after.reduce((m, t) => Math.max(m, t.duration), 0);
      console.log(`     plate: ${info.last.meshHexes.core} core hexes (grid ${info.last.meshHexes.grid}) in ${((Date.now() - t0) / 1000).toFixed(1)} s; ` +
        `longest main-thread task after the core finished ${worst.toFixed(0)} ms (${after.length} over 50 ms); timing ${JSON.stringify(info.timing)} from ${Math.round(info.shownAt)}`);
      for (const t of after) console.log(`       task ${t.duration.toFixed(0)} ms at ${t.start.toFixed(0)} (${t.phase})`);
      check(info.last.meshHexes.core > 600000, `only ${info.last.meshHexes.core} core hexes`);
      // The target is 100 ms (E2E_LONGTASK_STRICT=1, as tools/bench runs it). On a shared
      // 2-core machine under load every task stretches, so npm test holds the line at
      // 500 ms: the views built on the main thread took 2.4-2.8 s for a mesh this size.
      const limit = process.env.E2E_LONGTASK_STRICT === '1' ? 100 : 500;
      check(worst < limit, `a main-thread task of ${worst.toFixed(0)} ms after the run (limit ${limit} ms)`);
      await p.screenshot({ path: path.join(h.SHOTS, 'plate_700k.png') });
    } finally {
      await browser.close();
      fs.rmSync(dir, { recursive: true, force: true });
    }
  });
}
