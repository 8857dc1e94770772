"""The console's page in a real headless Chromium (Debian's), driven by Playwright (PyPI, told where the browser
is, so it downloads none): every agent shows up, rates are live, cells are updated in place, and the buttons start
and stop an episode through the recorder. Prints a JSON report; exits non-zero with the reason on failure.

    python tests/console_page.py URL SCREENSHOT.png
"""

import json
import shutil
import sys

from playwright.sync_api import expect, sync_playwright

url, screenshot = sys.argv[1], sys.argv[2]
chromium = shutil.which("chromium") or "/usr/bin/chromium"
args = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--disable-quic"]
expect.set_options(timeout=60_000)

with sync_playwright() as p:
    browser = p.chromium.launch(executable_path=chromium, args=args)
    page = browser.new_page(viewport={"width": 1280, "height": 860})
    page.goto(url)
    expect(page.locator("#conn")).to_have_text("live")
    for agent in ["edge", "robot", "recorder"]:
        expect(page.locator(f'tr[data-agent="{agent}"] td').nth(1)).to_have_text("up")
    # The glove's 100 Hz, or most of it on a busy machine: the rate the wait saw (read once, not again after it, as
    # the cell may change between two reads).
    glove_hz = page.wait_for_function(
        '''() => { const td = document.querySelector('tr[data-stream="glove/state"] td:nth-child(2)');
                 const hz = td ? parseFloat(td.textContent) : 0;
                 return hz > 50 ? hz : false; }''', timeout=60_000).json_value()
    expect(page.locator("#mode")).to_contain_text("attached")
    expect(page.locator("#episode")).to_contain_text("idle; 0 episodes")
    # Hold on to a cell: updated in place, it stays the same element while its text changes.
    cell = page.locator('tr[data-agent="edge"] td').nth(2).element_handle()
    received = page.locator('tr[data-stream="glove/state"] td').nth(4)
    first = int(received.text_content())
    expect(received).not_to_have_text(str(first))

    page.click("#start")
    expect(page.locator("#episode")).to_contain_text('recording episode 1 "pick"')
    expect(page.locator("#last")).to_contain_text('"episode":1')
    page.screenshot(path=screenshot, full_page=True)
    page.click("#stop")
    expect(page.locator("#episode")).to_contain_text("idle; 1 episodes")
    replaced = 0 if cell.evaluate("e => e.isConnected") else 1
    print(json.dumps({"glove_hz": glove_hz, "cells_replaced": replaced, "screenshot": screenshot}))
    browser.close()
