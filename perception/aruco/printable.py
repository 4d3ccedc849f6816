"""Printable markers: a PNG at a stated DPI and a PDF page of the true physical size."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from perception.aruco.dictionaries import generate_marker, marker_bits


class PrintableMarker(NamedTuple):
    png: Path
    pdf: Path
    marker_px: int  # side of the black square in the PNG
    total_mm: float  # side of the printed square including the quiet zone


def write_printable_marker(
    dictionary: str,
    marker_id: int,
    size_mm: float,
    out: str | os.PathLike,
    *,
    dpi: int = 600,
    quiet_zone_modules: float = 1.0,
) -> PrintableMarker:
    """Write ``<out>.png`` (at ``dpi``, stored in the file) and ``<out>.pdf`` (page of the true physical size) of
    a marker whose black square is ``size_mm`` wide, inside a white quiet zone of ``quiet_zone_modules`` modules
    (the detector needs at least one white module around the border), with a caption below it in the PDF."""
    from matplotlib.figure import Figure  # no pyplot: no global backend state
    from matplotlib.patches import Rectangle

    if not (math.isfinite(size_mm) and size_mm > 0):
        raise ValueError(f"size_mm must be positive and finite, got {size_mm}")
    if not 50 <= dpi <= 4800:
        raise ValueError(f"dpi must be in 50..4800, got {dpi}")
    if not (math.isfinite(quiet_zone_modules) and quiet_zone_modules >= 1):
        raise ValueError(
            f"quiet_zone_modules must be >= 1 (a white module around the border), got {quiet_zone_modules}"
        )
    base = Path(out)
    if base.suffix.lower() in (".png", ".pdf"):
        base = base.with_suffix("")
    base.parent.mkdir(parents=True, exist_ok=True)
    bits = marker_bits(dictionary) + 2
    quiet_mm = quiet_zone_modules * size_mm / bits
    total_mm = size_mm + 2 * quiet_mm
    side_px = round(size_mm / 25.4 * dpi)
    marker = generate_marker(dictionary, marker_id, side_px)
    q = round(quiet_mm / 25.4 * dpi)
    page = np.full((side_px + 2 * q, side_px + 2 * q), 255, np.uint8)
    page[q : q + side_px, q : q + side_px] = marker

    png, pdf = base.with_suffix(".png"), base.with_suffix(".pdf")
    from PIL import Image  # matplotlib's own dependency

    Image.fromarray(page).save(png, dpi=(dpi, dpi))

    band_mm = 8.0
    w_in, h_in = total_mm / 25.4, (total_mm + band_mm) / 25.4
    fig = Figure(figsize=(w_in, h_in))
    ax = fig.add_axes((0.0, band_mm / (total_mm + band_mm), 1.0, total_mm / (total_mm + band_mm)))
    ax.imshow(
        marker,
        cmap="gray",
        vmin=0,
        vmax=255,
        interpolation="none",
        extent=(quiet_mm, quiet_mm + size_mm, quiet_mm, quiet_mm + size_mm),
    )
    ax.set_xlim(0, total_mm)
    ax.set_ylim(0, total_mm)
    ax.add_patch(Rectangle((0, 0), total_mm, total_mm, fill=False, lw=0.3, ec="0.75"))
    ax.set_axis_off()
    fig.text(
        0.5,
        0.5 * band_mm / (total_mm + band_mm),
        f"{dictionary} id {marker_id}  |  marker {size_mm:g} mm (black square)  |  print at 100 %",
        ha="center",
        va="center",
        fontsize=min(7.0, 2.2 * w_in),
        color="0.4",
    )
    fig.savefig(pdf, dpi=dpi)
    return PrintableMarker(png, pdf, side_px, total_mm)
