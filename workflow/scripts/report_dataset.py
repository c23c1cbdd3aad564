"""Report of the synthetic training dataset: report/dataset.json, its plot and a contact sheet.

``dataset.json`` (eval.dataset_report.summarize): configurations and views, images per second, seconds per
configuration and per view, the material mix (share of material pixels by library kind and by class) and
histograms of diffuse / specular luminance and roughness. ``dataset.png``: the mix and the histograms.
``dataset_contact.png`` (sRGB): one row per configuration (``contact_sheet`` of them, evenly spaced over the
list: data.dataset.contact_configurations), its view_000: the photo, diffuse, specular x 4, roughness, normals
(0.5 + 0.5 n) and depth (near white, far black); the maps go through the same sRGB transfer as the photo.
"""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.colour import decode_8bit
from hybridscene.core.files import read_json, write_json
from hybridscene.core.image_io import read_ground_truth, read_photo, write_preview
from hybridscene.data.dataset import DatasetParams as Params
from hybridscene.data.dataset import contact_configurations
from hybridscene.eval.dataset_report import contact_sheet, plot_report, summarize

log = logging.getLogger(__name__)

SPECULAR_GAIN = 4.0  # the contact sheet shows specular F0 x 4 (dielectrics' 0.04 would be black)


def main(stats: list[str], report: str, plot: str, contact: str, params: Params) -> None:
    """Summarize the per-configuration ``stats`` files; the contact sheet reads their view_000."""
    stats = [stats] if isinstance(stats, str) else list(stats)
    data = [read_json(s) for s in stats]
    summary = summarize(data)
    log.info("%d configurations, %d views: %.2f images/s (%.2f rendering alone), %.1f s per configuration",
             summary["configurations"], summary["views"], summary["images_per_second"],
             summary["images_per_second_rendering"], summary["seconds_per_configuration"]["mean"])
    by_name = {Path(p).parent.name: p for p in stats}
    shown = contact_configurations(list(by_name), params.contact_sheet)
    rows = []
    for name in shown:
        capture = Path(by_name[name]).parent / "capture"
        photo = decode_8bit(read_photo(capture / "images" / "view_000.png"))
        gt = read_ground_truth(capture / "gt" / "view_000.exr")
        far = float(gt.depth[gt.valid].max()) if gt.valid.any() else 1.0
        depth = np.where(gt.valid, 1.0 - gt.depth / max(far, 1e-6), 0.0)
        normals = np.where(gt.valid[..., None], 0.5 + 0.5 * gt.normals, 0.0)
        rows.append([photo, gt.diffuse, np.clip(gt.specular * SPECULAR_GAIN, 0, 1),
                     np.repeat(gt.roughness[..., None], 3, -1), normals, np.repeat(depth[..., None], 3, -1)])
    write_preview(contact, contact_sheet(rows))
    columns = ["photo", "diffuse", f"specular x {SPECULAR_GAIN:g}", "roughness", "normal", "depth"]
    summary["contact_sheet"] = {"file": Path(contact).name, "columns": columns, "rows": shown}
    plot_report(summary, plot)
    write_json(report, summary)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("stats",), outputs=("report", "plot", "contact"))
