"""Shared by the Playwright tests: drag a viser slider the way a user does."""
from __future__ import annotations


def drag_slider(page, label_text: str, fraction: float) -> None:
    """Press the thumb of the slider labelled label_text and release it at `fraction` of its track."""
    label = page.locator("label", has_text=label_text).first
    label.wait_for(timeout=10_000)
    root = page.locator(f'[id="{label.get_attribute("for")}"]')
    root.evaluate("e => e.scrollIntoView({block: 'center'})")
    thumb = root.locator("[role=slider]").bounding_box()
    track = root.bounding_box()
    page.mouse.move(thumb["x"] + thumb["width"] / 2, thumb["y"] + thumb["height"] / 2)
    page.mouse.down()
    page.mouse.move(track["x"] + fraction * track["width"], thumb["y"] + thumb["height"] / 2, steps=4)
    page.mouse.up()
