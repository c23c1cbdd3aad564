"""Tables of the re-rendering comparison (issue 12, part 2): chosen settings against the full setting per edit.

Each row is a ``report/rerender/{edit}.json`` of ``compare_rerender``: the chosen and the full settings, their
seconds and their PSNR (dB, display images: linear x 2**exposure_ev, clipped, sRGB) against the reference.
"""

from __future__ import annotations


def summarize(rows: list[dict]) -> dict:
    """{"edits": rows, "goal": {"speedup_min", "psnr_loss_max_db", "met_all"}, "worst": {"speedup", "psnr_loss_db"}}."""
    return {"edits": rows, "goal": {"speedup_min": 3.0, "psnr_loss_max_db": 1.0,
                                    "met_all": bool(rows) and all(r["goal"]["met"] for r in rows)},
            "worst": {"speedup": min((r["speedup"] for r in rows), default=0.0),
                      "psnr_loss_db": max((r["psnr_loss_db"] for r in rows), default=0.0)}}


def _settings(s: dict) -> str:
    i = s["integrator"]
    depth = f" depth {i['max_depth']}" + (f" rr {i['rr_depth']}" if i.get("rr_depth", i["max_depth"]) != i["max_depth"]
                                          else "") if "max_depth" in i else ""
    sampler = s.get("sampler", "independent")
    text = f"{i['type']}{depth}, {s['spp']} spp" + ("" if sampler == "independent" else f" {sampler}")
    if s.get("denoise"):
        text += ", OIDN" + (f" ({s['guide_grid']}x{s['guide_grid']} guides)" if "guide_grid" in s else "")
    return text


def markdown(summary: dict) -> str:
    """The comparison as a Markdown table, one line per edit, and the goal."""
    lines = ["# Re-rendering: simulate only what the edit calls for", "",
             "| edit | size | chosen | chosen CPU s (wall) | chosen PSNR | full | full CPU s (wall) | full PSNR "
             "| reference | speed-up (CPU) | wall, with set-up | loss dB | goal |",
             "| --- | --- | --- | ---: | ---: | --- | ---: | ---: | --- | ---: | ---: | ---: | --- |"]

    def secs(t):
        return f"{t['cpu']:.1f} ({t['total']:.1f})" if "cpu" in t else f"- ({t['total']:.1f})"

    for r in summary["edits"]:
        c, f = r["chosen"], r["full"]
        lines.append(f"| {r['edit']} | {r['width']}x{r['height']} | {_settings(c)} | {secs(c['seconds'])} | "
                     f"{c['psnr_db']:.2f} | {_settings(f)} | {secs(f['seconds'])} | {f['psnr_db']:.2f} | "
                     f"{r['reference']['spp']} spp ({r['reference']['seconds']:.0f} s) | {r['speedup']:.1f}x | "
                     f"{r.get('speedup_with_setup', r['speedup']):.1f}x | "
                     f"{r['psnr_loss_db']:.2f} | {'met' if r['goal']['met'] else 'NOT met'} |")
    g = summary["goal"]
    lines += ["", f"Goal: chosen >= {g['speedup_min']:g}x faster than the full setting at <= {g['psnr_loss_max_db']:g} "
              f"dB PSNR loss against the reference, on every edit: {'met' if g['met_all'] else 'NOT met'} "
              f"(worst: {summary['worst']['speedup']:.1f}x, {summary['worst']['psnr_loss_db']:.2f} dB).",
              "", "PSNR: display images (linear x 2^exposure_ev, clipped, sRGB) against the reference. Chosen seconds "
              "include the two pilot renders and OIDN. The speed-up is on process CPU seconds (all threads; wall "
              "seconds on a shared machine measure the other jobs too); 'wall, with set-up' is on wall seconds with "
              "each setting's once-per-process kernel compilation and OIDN start (setup_seconds).", ""]
    for r in summary["edits"]:
        lines.append(f"- {r['edit']}: " + "; ".join(r["chosen"]["reasons"]))
    return "\n".join(lines) + "\n"
