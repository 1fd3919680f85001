"""Add-on preferences and a typed accessor (the VRM add-on's pattern).

``get_preferences(context)`` always returns a :class:`Preferences` value, also when the
add-on's preferences are not available (registered from a test or ``python -m`` without
being enabled as an add-on): then the defaults apply.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

ADDON_ID = __package__ or "nifty_blender"

DEVICE_ITEMS = (
    ("CPU", "CPU", "Run the model on the processor (always available)"),
    ("CUDA", "CUDA", "An NVIDIA GPU, when the bundled torch supports it (else the CPU is used)"),
    ("MPS", "Metal (MPS)", "Apple silicon GPU, when the bundled torch supports it (else the CPU is used)"),
)


def user_dir(subdir: str) -> str:
    """A writable folder for this extension: ``bpy.utils.extension_path_user`` when it is
    installed as an extension, otherwise $NIFTY_CACHE_DIR or ~/.cache/nifty-blender."""
    try:
        return bpy.utils.extension_path_user(ADDON_ID, path=subdir, create=True)
    except (ValueError, AttributeError, OSError):  # not an extension (bl_ext.*), or Blender < 4.2
        base = os.environ.get("NIFTY_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "nifty-blender")
        path = os.path.join(base, subdir)
        try:
            os.makedirs(path, exist_ok=True)
        except OSError:
            pass
        return path


class NIFTY_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    device: EnumProperty(name="Device", items=DEVICE_ITEMS, default="CPU",
                         description="Where the motion model runs")
    threads: IntProperty(name="Threads", default=0, min=0, max=256,
                         description="CPU threads for the model (0: automatic: one per physical core, less one "
                                     "for Blender, at most 4; more threads than free cores slow it down)")
    weights_dir: StringProperty(name="Weights", subtype="DIR_PATH", default="",
                                description="Folder with the model weights (one sub-folder per action); "
                                            "empty: the weights shipped with the extension")
    cache_dir: StringProperty(name="Cache", subtype="DIR_PATH", default="",
                              description="Where caches and bone-map presets live; empty: the extension's user folder")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "device")
        import sys

        torch = sys.modules.get("torch")
        if torch is not None and self.device != "CPU":
            ok = torch.cuda.is_available() if self.device == "CUDA" else torch.backends.mps.is_available()
            if not ok:
                layout.label(text="Not available in this torch build: the CPU is used", icon="ERROR")
        layout.prop(self, "threads")
        layout.prop(self, "weights_dir")
        layout.prop(self, "cache_dir")
        prefs = get_preferences(context)
        layout.label(text=f"Cache: {prefs.cache_dir}")


@dataclass(frozen=True)
class Preferences:
    device: str = "CPU"
    threads: int = 0
    weights_dir: str = ""
    cache_dir: str = ""

    @property
    def bone_map_dir(self) -> str:
        """The bone-map preset folder: $NIFTY_BONE_MAP_DIR, else ``<cache>/bone_maps``.
        (Read through :func:`nifty_blender.character.available_bone_maps` only.)"""
        return os.environ.get("NIFTY_BONE_MAP_DIR") or os.path.join(self.cache_dir, "bone_maps")

    def as_dict(self) -> dict:
        return {"device": self.device, "threads": self.threads, "weights_dir": self.weights_dir,
                "cache_dir": self.cache_dir}


def get_preferences(context=None) -> Preferences:
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID) if context.preferences else None
    raw = getattr(addon, "preferences", None) if addon is not None else None
    if raw is None:
        return Preferences(cache_dir=user_dir("cache"))
    return Preferences(
        device=str(raw.device), threads=int(raw.threads),
        weights_dir=bpy.path.abspath(raw.weights_dir) if raw.weights_dir else "",
        cache_dir=bpy.path.abspath(raw.cache_dir) if raw.cache_dir else user_dir("cache"),
    )


CLASSES = (NIFTY_AP_preferences,)
