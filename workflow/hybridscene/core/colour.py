"""Colour transfer functions. Linear float32 inside the pipeline; 8-bit sRGB only at the borders."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import param

REC709_WEIGHTS = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
TRANSFERS = ("srgb", "gamma2.2")


@dataclass
class DecodeParams:
    """Parameters of the ``decode_image`` stage (config section ``colour``)."""

    transfer: str = param("srgb", "transfer function of the 8-bit input photos", choices=TRANSFERS)


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear float32 (IEC 61966-2-1 piecewise curve)."""
    s = np.asarray(srgb, dtype=np.float32)
    return np.where(s <= 0.04045, s / 12.92, ((s + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear values -> sRGB-encoded float32 in [0, 1] (input clipped to [0, 1])."""
    x = np.clip(np.asarray(linear, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)


def decode_8bit(image_u8: np.ndarray, transfer: str = "srgb") -> np.ndarray:
    """(H, W, C) uint8 camera values -> (H, W, C) linear float32 in [0, 1]."""
    if image_u8.dtype != np.uint8:
        raise ValueError(f"decode_8bit expects uint8, got {image_u8.dtype}")
    x = image_u8.astype(np.float32) / 255.0
    if transfer == "srgb":
        return srgb_to_linear(x)
    if transfer == "gamma2.2":
        return np.power(x, 2.2).astype(np.float32)
    raise ValueError(f"unknown transfer function {transfer!r}; expected one of {TRANSFERS}")


def encode_8bit(linear: np.ndarray, transfer: str = "srgb") -> np.ndarray:
    """(H, W, C) linear float -> (H, W, C) uint8, rounded to nearest. HDR values (> 1, +inf) give 255 and
    negative values give 0 (clipped before the cast, never wrapped); NaN raises ``ValueError`` (it would
    silently become 0)."""
    linear = np.asarray(linear)
    if np.isnan(linear).any():
        raise ValueError(f"encode_8bit: {int(np.isnan(linear).sum())} NaN value(s) in the linear image")
    if transfer == "srgb":
        x = linear_to_srgb(linear)
    elif transfer == "gamma2.2":
        x = np.power(np.clip(linear, 0, 1), 1 / 2.2)
    else:
        raise ValueError(f"unknown transfer function {transfer!r}; expected one of {TRANSFERS}")
    return np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)


def luminance(linear_rgb: np.ndarray) -> np.ndarray:
    """(..., 3) linear RGB -> (...) Rec. 709 luminance."""
    return np.asarray(linear_rgb, dtype=np.float32) @ REC709_WEIGHTS
