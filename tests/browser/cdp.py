"""A minimal Chrome DevTools Protocol client over websockets, for the browser tests: start
Debian's headless chromium with a fresh profile, attach to its page, call methods, evaluate
JavaScript, wait for conditions, and take screenshots once the picture is stable."""
import asyncio, base64, json, os, subprocess, tempfile, time, urllib.request
from contextlib import asynccontextmanager

import websockets

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--remote-debugging-port=0"]


class Page:
    def __init__(self, ws):
        self.ws, self.next_id = ws, 0

    async def call(self, method, **params):
        self.next_id += 1
        mine = self.next_id
        await self.ws.send(json.dumps({"id": mine, "method": method, "params": params}))
        while True:
            msg = json.loads(await self.ws.recv())
            if msg.get("id") == mine:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg["result"]

    async def js(self, expression):
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        return result["result"].get("value")

    async def until(self, expression, timeout, what):
        deadline = time.time() + timeout
        while time.time() < deadline:
            value = await self.js(expression)
            if value:
                return value
            await asyncio.sleep(0.2)
        raise TimeoutError(f"timed out waiting for {what}")

    async def screenshot(self):
        return base64.b64decode((await self.call("Page.captureScreenshot", format="png"))["data"])

    async def stable_screenshot(self, settle=2.0, timeout=45.0):
        """Screenshots until two in a row are identical (the viewer fades in and loads its
        geometry asynchronously), at most `timeout` seconds."""
        deadline = time.time() + timeout
        previous = await self.screenshot()
        while time.time() < deadline:
            await asyncio.sleep(settle)
            current = await self.screenshot()
            if current == previous:
                return current
            previous = current
        return previous


@asynccontextmanager
async def browser(width=1280, height=800):
    profile = tempfile.mkdtemp()
    chrome = subprocess.Popen(["chromium", *FLAGS, f"--window-size={width},{height}", f"--user-data-dir={profile}", "about:blank"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port_file = os.path.join(profile, "DevToolsActivePort")
        for _ in range(400):
            if os.path.exists(port_file) and open(port_file).read().strip():
                break
            time.sleep(0.05)
        port = open(port_file).read().split()[0]
        targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list"))
        ws_url = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
        async with websockets.connect(ws_url, max_size=None) as ws:
            page = Page(ws)
            await page.call("Page.enable")
            yield page
    finally:
        chrome.kill()
        chrome.wait()
