"""Drives the scanforge page in headless Chromium over the DevTools protocol, as a person would:
choose an archive in the upload form, submit it, wait for the job row to reach `succeeded`, open
the job (which embeds the viewer), and take a screenshot.

Usage: drive_page.py BASE_URL ARCHIVE OUT_PNG
Prints one JSON line: {"job": id, "state": ..., "viewer": [x, y, w, h], "viewer_src": ...}.
Needs `websockets` (PyPI) and Debian's chromium.
"""
import asyncio, json, os, sys

from cdp import browser


async def main(base, archive, out_png):
    async with browser(1280, 1600) as page:
        await page.call("Page.navigate", url=base + "/")
        await page.until("document.readyState === 'complete' && !!document.getElementById('upload-form')", 30, "the page")
        root = await page.call("DOM.getDocument")
        node = await page.call("DOM.querySelector", nodeId=root["root"]["nodeId"], selector="#archive")
        await page.call("DOM.setFileInputFiles", nodeId=node["nodeId"], files=[os.path.abspath(archive)])
        await page.js("document.getElementById('archive').dispatchEvent(new Event('change'))")
        await page.js("document.getElementById('upload-form').requestSubmit()")
        status = await page.until(
            "(t => t.startsWith('Queued job') ? t : null)(document.getElementById('upload-status').textContent)", 60, "the upload")
        job = status.split()[2].rstrip(".")
        state = await page.until(
            f"(r => r && r.dataset.state === 'succeeded' ? r.dataset.state : null)(document.querySelector('tr.job[data-id=\"{job}\"]'))",
            180, "the job to succeed")
        await page.js(f"document.querySelector('tr.job[data-id=\"{job}\"]').click()")
        src = await page.until("(f => f && !f.hidden && f.getAttribute('src'))(document.getElementById('detail-viewer'))", 30, "the viewer")
        await page.js("document.getElementById('detail-viewer').scrollIntoView()")
        await page.until("(f => f.contentDocument && f.contentDocument.querySelector('canvas') !== null)(document.getElementById('detail-viewer'))", 60, "the viewer's canvas")
        # The accuracy histogram drawn from the job's metrics: its bars and the total they count.
        histogram = await page.until(
            "(s => s && s.querySelectorAll('rect.bin').length ? {bins: s.querySelectorAll('rect.bin').length,"
            " counted: [...s.querySelectorAll('rect.bin')].reduce((a, r) => a + +r.dataset.count, 0)} : null)"
            "(document.querySelector('#detail-accuracy svg.histogram'))", 30, "the accuracy histogram")
        # The removal-rate chart of the dedupe stage's comparison rows: one bar per method.
        removal = await page.until(
            "(s => s && s.querySelectorAll('rect').length ? [...s.querySelectorAll('rect')].map(r => +r.getAttribute('width')) : null)"
            "(document.querySelector('#detail-plots svg'))", 30, "the removal chart")
        # The upsampling stage's confidence histogram and its table against the true surface.
        confidence = await page.until(
            "(s => s && s.querySelectorAll('rect.bin').length ? {bins: s.querySelectorAll('rect.bin').length,"
            " counted: [...s.querySelectorAll('rect.bin')].reduce((a, r) => a + +r.dataset.count, 0)} : null)"
            "(document.querySelector('#detail-plots figure.confidence svg.histogram'))", 30, "the confidence histogram")
        surface_rows = await page.js(
            "[...document.querySelectorAll('#detail-plots table.nearest tbody tr')].map(r => r.cells[0].textContent)")
        png = await page.stable_screenshot()
        rect = await page.js("(r => [r.x, r.y, r.width, r.height])(document.getElementById('detail-viewer').getBoundingClientRect())")
        with open(out_png, "wb") as f:
            f.write(png)
        # A second picture of the job's figures (stage chart, tables, accuracy histogram).
        await page.js("document.getElementById('detail-chart').scrollIntoView()")
        with open(out_png[:-4] + "-metrics.png", "wb") as f:
            f.write(await page.stable_screenshot())
        # A third of the upsampling stage's figures (confidence histogram, Table 1 tables).
        await page.js("document.querySelector('#detail-plots figure.confidence').previousElementSibling.scrollIntoView()")
        with open(out_png[:-4] + "-upsample.png", "wb") as f:
            f.write(await page.stable_screenshot())
        print(json.dumps({"job": job, "state": state, "viewer": rect, "viewer_src": src, "histogram": histogram, "removal_widths": removal,
                          "confidence": confidence, "surface_rows": surface_rows}), flush=True)


if __name__ == "__main__":
    asyncio.run(main(*sys.argv[1:4]))
