"""The recording layout of the panel picture (tools/render_panel.py, which loads this
file by path) and of tests/addon/test_panel_picture.py, which checks the recorded tree.

The REAL ``draw()`` of every panel in ``nifty_blender/panels.py`` is called with a
*recording layout* as ``self.layout``. It records the widgets the panel asks for, with
the labels, values and operator names read from the real RNA (a property's UI name, its
current value: enum item name, checkbox, number, slider fill, pointer's object name; an
operator's ``bl_label``). Unknown layout calls, properties, operator properties and
icon names raise, so the picture cannot silently drift from the panel.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass, field

import numpy as np


# ---------------------------------------------------------------------------------------
# The recording layout


@dataclass
class Widget:
    """One widget a panel asked for."""

    kind: str                   # label, prop, operator, menu_enum, progress, prop_search, separator
    text: str = ""              # what the widget says (a prop's label, a button's text)
    icon: str = "NONE"
    prop_type: str = ""         # prop: BOOLEAN, INT, FLOAT, ENUM, POINTER, STRING
    identifier: str = ""        # prop: the property's identifier; operator: its idname
    value: str = ""             # the displayed value (enum item name, number, object name)
    checked: bool = False       # BOOLEAN props
    fraction: float | None = None  # slider fill (0-1) when drawn as a slider
    depress: bool = False
    split: bool = False         # use_property_split when it was added
    op_props: dict = field(default_factory=dict)
    factor: float = 1.0         # separator / progress


def _icon_names() -> frozenset:
    import bpy

    return frozenset(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())


def _check_icon(icon: str) -> str:
    if icon not in _ICONS[0]:
        raise ValueError(f"unknown icon {icon!r}")
    return icon


_ICONS: list = [frozenset()]


def operator_label(idname: str) -> str:
    """An operator's UI name (its ``bl_label``) from its idname ("nifty.generate_sit")."""
    import bpy

    module, _, name = idname.partition(".")
    try:
        return getattr(getattr(bpy.ops, module), name).get_rna_type().name
    except (AttributeError, KeyError) as exc:
        raise ValueError(f"unknown operator {idname!r}") from exc


def _strip_zeros(s: str) -> str:
    return s.rstrip("0").rstrip(".") if "." in s else s


def format_value(data, name: str, rna) -> str:
    """A number as Blender shows it: the property's precision; with a unit, trailing
    zeros dropped and the unit added."""
    v = getattr(data, name)
    if rna.type == "INT":
        subtype = rna.subtype
        return f"{v}%" if subtype == "PERCENTAGE" else str(v)
    unit = rna.unit
    prec = max(int(rna.precision), 0)
    if unit == "TIME_ABSOLUTE":
        return _strip_zeros(f"{v:.{prec}f}") + " s"
    if unit == "LENGTH":
        return _strip_zeros(f"{v:.{prec}f}") + " m"
    if unit == "ROTATION":
        return _strip_zeros(f"{math.degrees(v):.{prec}f}") + "\u00b0"
    if rna.subtype == "PERCENTAGE":
        return f"{v:.{prec}f}%"
    return f"{v:.{prec}f}"


class OperatorProps:
    """What ``layout.operator()`` returns: setting a property checks it exists on the operator."""

    def __init__(self, idname: str, store: dict):
        import bpy

        module, _, name = idname.partition(".")
        rna = getattr(getattr(bpy.ops, module), name).get_rna_type()
        object.__setattr__(self, "_names", {p.identifier for p in rna.properties} - {"rna_type"})
        object.__setattr__(self, "_idname", idname)
        object.__setattr__(self, "_store", store)

    def __setattr__(self, key, value):
        if key not in self._names:
            raise AttributeError(f"operator {self._idname} has no property {key!r}")
        self._store[key] = value

    def __getattr__(self, key):
        if key.startswith("_"):
            raise AttributeError(key)
        try:
            return self._store[key]
        except KeyError:
            raise AttributeError(key) from None


class RecordingLayout:
    """A stand-in for ``bpy.types.UILayout`` that records what a panel draws.

    Implements what the NIFTY panels use; anything else raises AttributeError, so a
    panel that starts using a new kind of widget fails the picture's test instead of
    silently missing from the picture."""

    _ATTRS = ("use_property_split", "use_property_decorate", "scale_x", "scale_y", "enabled", "active",
              "alert", "alignment", "emboss", "operator_context", "activate_init")

    def __init__(self, kind: str = "root", align: bool = False, parent: RecordingLayout | None = None,
                 factor: float = 0.0, heading: str = ""):
        self.kind = kind
        self.align = align
        self.factor = factor
        self.heading = heading
        self.children: list[RecordingLayout | Widget] = []
        # Sub-layouts inherit the property split and the enabled/active/alert state.
        self.use_property_split = parent.use_property_split if parent else False
        self.use_property_decorate = parent.use_property_decorate if parent else False
        self.enabled = parent.enabled if parent else True
        self.active = parent.active if parent else True
        self.alert = parent.alert if parent else False
        self.scale_x = 1.0
        self.scale_y = 1.0
        self.alignment = "EXPAND"
        self.emboss = "NORMAL"
        self.operator_context = "INVOKE_DEFAULT"
        self.activate_init = False

    def __setattr__(self, key, value):
        if key not in self._ATTRS and key not in ("kind", "align", "factor", "heading", "children"):
            raise AttributeError(f"UILayout has no attribute {key!r} (not recorded)")
        object.__setattr__(self, key, value)

    def __getattr__(self, key):  # only called for what is not there
        raise AttributeError(f"RecordingLayout does not implement UILayout.{key}; add it to tools/render_panel.py")

    # -- sub-layouts
    def _sub(self, kind, align=False, factor=0.0, heading=""):
        sub = RecordingLayout(kind, align, parent=self, factor=factor, heading=heading)
        self.children.append(sub)
        return sub

    def column(self, *, align=False, heading="", heading_ctxt="", translate=True):
        return self._sub("column", align, heading=heading)

    def row(self, *, align=False, heading="", heading_ctxt="", translate=True):
        return self._sub("row", align, heading=heading)

    def box(self):
        return self._sub("box")

    def split(self, *, factor=0.0, align=False):
        return self._sub("split", align, factor=factor)

    # -- widgets
    def _add(self, w: Widget) -> Widget:
        self.children.append(w)
        return w

    def label(self, *, text="", text_ctxt="", translate=True, icon="NONE", icon_value=0):
        self._add(Widget("label", text=text, icon=_check_icon(icon)))

    def separator(self, *, factor=1.0, type="AUTO"):
        self._add(Widget("separator", factor=factor))

    def progress(self, *, text="", text_ctxt="", translate=True, factor=0.0, type="BAR"):
        self._add(Widget("progress", text=text, fraction=float(factor), value=type))

    def operator(self, operator, *, text=None, text_ctxt="", translate=True, icon="NONE", emboss=True,
                 depress=False, icon_value=0, search_weight=0.0):
        w = self._add(Widget("operator", text=operator_label(operator) if text is None else text,
                             icon=_check_icon(icon), identifier=operator, depress=bool(depress)))
        return OperatorProps(operator, w.op_props)

    def operator_menu_enum(self, operator, property, *, text=None, text_ctxt="", translate=True, icon="NONE"):
        import bpy

        module, _, name = operator.partition(".")
        rna = getattr(getattr(bpy.ops, module), name).get_rna_type()
        if property not in rna.properties.keys():
            raise AttributeError(f"operator {operator} has no property {property!r}")
        self._add(Widget("menu_enum", text=operator_label(operator) if text is None else text,
                         icon=_check_icon(icon), identifier=operator))

    def prop(self, data, property, *, text=None, text_ctxt="", translate=True, icon="NONE", placeholder="",
             expand=False, slider=False, toggle=-1, icon_only=False, event=False, full_event=False,
             emboss=True, index=-1, icon_value=0, invert_checkbox=False):
        rna = _rna_property(data, property)
        w = Widget("prop", text=rna.name if text is None else text, icon=_check_icon(icon), prop_type=rna.type,
                   identifier=property, split=self.use_property_split)
        value = getattr(data, property)
        if rna.type == "BOOLEAN":
            w.checked = bool(value) != bool(invert_checkbox)
        elif rna.type == "ENUM":
            import bpy

            w.value = bpy.types.UILayout.enum_item_name(data, property, value) or str(value)
        elif rna.type in ("INT", "FLOAT"):
            w.value = format_value(data, property, rna)
            if slider or (rna.type == "INT" or rna.unit == "NONE") and rna.subtype == "FACTOR":
                lo, hi = rna.soft_min, rna.soft_max
                w.fraction = float(np.clip((value - lo) / (hi - lo), 0, 1)) if hi > lo else 0.0
        elif rna.type == "POINTER":
            w.value = value.name if value is not None else ""
            w.icon = icon if icon != "NONE" else "OBJECT_DATA"
        elif rna.type == "STRING":
            w.value = str(value)
        else:
            raise NotImplementedError(f"prop() of a {rna.type} property ({property!r}) is not drawn")
        self._add(w)

    def prop_search(self, data, property, search_data, search_property, *, text=None, text_ctxt="",
                    translate=True, icon="NONE", results_are_suggestions=False):
        rna = _rna_property(data, property)
        _rna_property(search_data, search_property)
        self._add(Widget("prop_search", text=rna.name if text is None else text, icon=_check_icon(icon),
                         prop_type=rna.type, identifier=property, value=str(getattr(data, property)),
                         split=self.use_property_split))


def _rna_property(data, name):
    try:
        return data.bl_rna.properties[name]
    except KeyError:
        raise AttributeError(f"{data.bl_rna.identifier} has no property {name!r}") from None


@dataclass
class PanelRecord:
    idname: str
    label: str
    parent: str | None
    closed: bool
    layout: RecordingLayout | None  # None: drawn closed (header only)


def record_panels(context) -> list[PanelRecord]:
    """Call the real ``draw()`` of each NIFTY panel (in registration order) with a
    recording layout; closed-by-default panels are recorded as their header only."""
    from nifty_blender import panels

    if not _ICONS[0]:
        _ICONS[0] = _icon_names()
    out = []
    for cls in panels.CLASSES:
        poll = getattr(cls, "poll", None)
        if poll is not None and not poll(context):
            continue
        closed = "DEFAULT_CLOSED" in getattr(cls, "bl_options", set())
        layout = None
        if not closed:
            layout = RecordingLayout()
            cls.draw(types.SimpleNamespace(layout=layout, bl_label=cls.bl_label, bl_idname=cls.bl_idname), context)
        out.append(PanelRecord(cls.bl_idname, cls.bl_label, getattr(cls, "bl_parent_id", None) or None, closed,
                               layout))
    return out


def iter_widgets(node):
    for child in node.children:
        if isinstance(child, Widget):
            yield child
        else:
            yield from iter_widgets(child)


def texts(node) -> list[str]:
    """Every string the picture shows for a recorded layout (labels, values, button texts)."""
    out = []
    for w in iter_widgets(node):
        out += [t for t in (w.text, w.value) if t]
    return out
