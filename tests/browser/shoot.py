"""Screenshot of a page once it is stable. Usage: shoot.py URL OUT_PNG"""
import asyncio, sys

from cdp import browser


async def main(url, out):
    async with browser() as page:
        await page.call("Page.navigate", url=url)
        await page.until("document.readyState === 'complete'", 30, "the page")
        with open(out, "wb") as f:
            f.write(await page.stable_screenshot())


if __name__ == "__main__":
    asyncio.run(main(*sys.argv[1:3]))
