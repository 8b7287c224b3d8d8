"""The operator console in a real browser (Debian's headless Chromium through selenium): the
demo trial runs live to its report, a second trial is ABORTed (the fault, the hold and the
aborted report shown), an invalid upload shows its field error and starts nothing. A
screenshot of each stage goes to out/console-test/ (checked non-blank).
"""
import json
import os
from pathlib import Path
import shutil
import tempfile
import time

import numpy as np
import pytest
from test_console import BAD_PROTOCOL, Console

from helpers.processes import REPO

CHROMIUM = Path('/usr/bin/chromium')
CHROMEDRIVER = Path('/usr/bin/chromedriver')
SHOTS = REPO / 'out' / 'console-test'
# without the background-networking flags Chromium tries the (closed) network
CHROMIUM_FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                  '--no-first-run', '--disable-background-networking',
                  '--disable-component-update', '--disable-sync', '--window-size=1600,1100')
TRIAL_TIMEOUT = 400.0  # s: the demo's 33.5 s in lockstep on a loaded 2-core host


@pytest.fixture
def browser(tmp_path):
    if not CHROMIUM.is_file():
        pytest.skip(f'{CHROMIUM} is missing (tools/bootstrap.sh --browser installs it)')
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix='hexabio-chromium-')
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (*CHROMIUM_FLAGS, f'--user-data-dir={profile}'):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def wait_for(driver, condition, timeout: float, what: str):
    """Poll condition(driver) until truthy; its value, or fail naming what and the page's
    status line."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition(driver)
        if value:
            return value
        time.sleep(0.25)
    state = driver.execute_script("return document.getElementById('trial-state').textContent")
    raise AssertionError(f'{what}: not within {timeout} s (page: {state})')


def text(driver, element_id: str) -> str:
    return driver.execute_script(f"return document.getElementById('{element_id}').textContent")


def visible(driver, element_id: str) -> bool:
    return driver.execute_script(f"return !document.getElementById('{element_id}').hidden")


def points(driver) -> int:
    """Samples in the command-vs-measured plot's first trace (x command)."""
    return driver.execute_script(
        "const d = document.getElementById('plot-pose').data;"
        "return d && d[0] ? d[0].x.length : 0;")


def screenshot(driver, name: str) -> Path:
    """Write out/console-test/<name>.png; fail when it is blank (no pixel variance)."""
    from PIL import Image

    SHOTS.mkdir(parents=True, exist_ok=True)
    path = SHOTS / f'{name}.png'
    driver.save_screenshot(str(path))
    pixels = np.asarray(Image.open(path).convert('L'), dtype=float)
    assert pixels.var() > 100.0, f'{path} is blank (variance {pixels.var():.1f})'
    print(f'screenshot {path}: variance {pixels.var():.0f}')
    return path


def choose(driver, element_id: str, value: str) -> None:
    driver.execute_script(
        f"const s = document.getElementById('{element_id}'); s.value = {json.dumps(value)};"
        "s.dispatchEvent(new Event('change'));")


def test_the_console_runs_aborts_and_reports_trials_in_a_browser(install_dir, browser,
                                                                  tmp_path):
    console = Console(tmp_path)
    try:
        _run(browser, console, tmp_path)
    finally:
        console.stop()


def _run(driver, console: Console, tmp_path: Path) -> None:
    from selenium.webdriver.common.by import By

    driver.get(console.url)
    wait_for(driver, lambda d: 'demo' in [o.get_attribute('value') for o in
                                          d.find_elements(By.CSS_SELECTOR, '#protocol option')],
             30, 'the shipped protocols listed')
    screenshot(driver, '1-loaded')

    # 1. the demo, lockstep: live plots and progress, then its report
    choose(driver, 'protocol', 'demo')
    choose(driver, 'clock', 'lockstep')
    driver.find_element(By.ID, 'start').click()
    wait_for(driver, lambda d: points(d) > 20, TRIAL_TIMEOUT, 'live samples plotted')
    first_points, first_progress = points(driver), text(driver, 'progress-text')
    width = driver.execute_script(
        "return parseFloat(document.getElementById('progress-bar').style.width)")
    wait_for(driver, lambda d: points(d) > first_points + 20, 60, 'the live plots update')
    wait_for(driver, lambda d: driver.execute_script(
        "return parseFloat(document.getElementById('progress-bar').style.width)") > width,
        60, 'the progress advances')
    assert text(driver, 'progress-text') != first_progress
    assert 'running demo' in text(driver, 'trial-state')
    screenshot(driver, '2-demo-live')
    wait_for(driver, lambda d: d.find_elements(By.CSS_SELECTOR, '#rms-table tbody tr'),
             TRIAL_TIMEOUT, "the demo's report (RMS table)")
    assert text(driver, 'report-verdict') == 'valid'
    rms_rows = driver.find_elements(By.CSS_SELECTOR, '#rms-table tbody tr')
    assert rms_rows[0].find_element(By.TAG_NAME, 'td').text == 'RMS tracking error'
    assert driver.find_elements(By.CSS_SELECTOR, '#report img')  # its PNG plots
    assert 'finished demo: exit 0' in text(driver, 'trial-state')
    demo_dir = console.json('/api/status')['trial']['dir']
    screenshot(driver, '3-demo-report')

    # 2. a second trial, ABORTed: the fault, the hold, the aborted report
    driver.find_element(By.ID, 'start').click()
    wait_for(driver, lambda d: 'running demo' in text(d, 'trial-state')
             and console.json('/api/status')['live']['t'] > 1.0, TRIAL_TIMEOUT,
             'the second trial streaming')
    driver.find_element(By.ID, 'abort').click()
    wait_for(driver, lambda d: visible(d, 'fault-banner'), 30, 'the fault shown')
    assert 'console: operator pressed ABORT' in text(driver, 'fault-banner')
    wait_for(driver, lambda d: visible(d, 'hold-banner'), 60, 'the hold shown')
    assert 'MODE_HOLD' in text(driver, 'hold-banner')
    assert 'FAULT_OPERATOR_ABORT' in text(driver, 'log')
    screenshot(driver, '4-aborted-live')
    wait_for(driver, lambda d: d.find_elements(By.ID, 'report-aborted')
             and text(d, 'report-aborted'), TRIAL_TIMEOUT, 'the aborted report')
    assert text(driver, 'report-verdict') == 'INVALID'
    assert 'operator' in text(driver, 'report-aborted')
    aborted = console.json('/api/status')['trial']
    report = json.loads((console.out / aborted['reports'][0] / 'report.json').read_text())
    assert 'operator pressed ABORT' in report['run']['aborted'] and report['valid'] is False
    screenshot(driver, '5-aborted-report')

    # 3. an invalid upload: the field's error beside it, nothing started
    bad = tmp_path / 'bad_protocol.yaml'
    bad.write_text(BAD_PROTOCOL)
    driver.find_element(By.ID, 'protocol-file').send_keys(str(bad))
    wait_for(driver, lambda d: visible(d, 'protocol-error'), 30, 'the upload error')
    assert 'phases.0.axes.x.frequency' in text(driver, 'protocol-error')
    assert 'bad_protocol.yaml' not in text(driver, 'protocol')  # not offered
    time.sleep(1.0)
    assert console.json('/api/status')['trial']['id'] == aborted['id']  # nothing started
    screenshot(driver, '6-invalid-upload')

    # earlier trials: both listed, the first opens again
    driver.find_element(By.ID, 'refresh-trials').click()
    wait_for(driver, lambda d: len(d.find_elements(By.CSS_SELECTOR, '#trials tbody tr')) >= 2,
             20, 'the earlier trials listed')
    rows = driver.find_elements(By.CSS_SELECTOR, '#trials tbody tr')
    row = next(r for r in rows if r.find_element(By.TAG_NAME, 'td').text == demo_dir)
    row.find_element(By.TAG_NAME, 'button').click()
    wait_for(driver, lambda d: text(d, 'report-verdict') == 'valid', 20, 'the demo reopened')
    print(f'screenshots in {SHOTS}; trials in {console.out}; '
          f'display {os.environ.get("DISPLAY", "headless")}')
