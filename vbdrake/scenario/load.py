"""Loading a scenario file, its ``--set`` overrides (with the keys users know from before the
robot x scene x perception x tasks schema), and its validation.

``--set KEY=VALUE`` reaches any field by its dotted path, list items by index and tagged
union members by their fields: ``tasks[0].goal=[-2,0]``, ``perception[0].camera_period=0.2``,
``robot.neck_tilt_deg=20``. The keys of the flat schema keep working where the scenario has
that meaning (:data:`ALIASES`): ``reference_velocity``, ``stop_time`` and ``commands`` reach
the velocity task; ``closed_loop`` and ``fall_distance`` the robot; ``planner.*``,
``servo.*``, ``reconstruction.*``, ``rough.*`` and ``humanoid.*`` the task, perception item,
constraint or robot that now holds them (``servo.poster_center`` is ``scene.posters[0].center``,
``reconstruction.stairs.rise`` is ``scene.stairs.rise``...).
"""

from __future__ import annotations

import dataclasses as dc
import math
import re
import typing

from vbdrake.scenario import schema as S

# old key (a field, or a prefix ending in ".") -> (where it is now, the tag of the list item
# that holds it: None for a plain path)
ALIASES = {
    "reference_velocity": ("tasks[{i}].reference_velocity", "Velocity"),
    "stop_time": ("tasks[{i}].stop_time", "Velocity"),
    "commands": ("tasks[{i}].commands", "Velocity"),
    "closed_loop": ("robot.closed_loop", None),
    "fall_distance": ("robot.fall_distance", None),
    "humanoid.": ("robot.", None),
    "planner.obstacles": ("scene.obstacles", None),
    "planner.": ("tasks[{i}].", "Planner"),
    "servo.poster_center": ("scene.posters[0].center", None),
    "servo.poster_yaw": ("scene.posters[0].yaw", None),
    "servo.poster_size": ("scene.posters[0].size", None),
    "servo.occlusions": ("scene.occlusions", None),
    "servo.camera_period": ("perception[{i}].camera_period", "MarkerFeatures"),
    "servo.": ("tasks[{i}].", "Servo"),
    "reconstruction.scene": ("scene.terrain", None),
    "reconstruction.width": ("robot.camera.width", None),
    "reconstruction.height": ("robot.camera.height", None),
    "reconstruction.baseline": ("robot.camera.baseline", None),
    "reconstruction.objects": ("scene.objects", None),
    "reconstruction.stairs": ("scene.stairs", None),
    "reconstruction.": ("perception[{i}].", "StereoTsdf"),
    "rough.neck_tilt_deg": ("robot.neck_tilt_deg", None),
    "rough.map_length": ("perception[{i}].map_length", "StereoTsdf"),
    "rough.map_half_width": ("perception[{i}].map_half_width", "StereoTsdf"),
    "rough.footholds.": ("constraints[{i}].", "Footholds"),
    "rough.known_start": ("constraints[{i}].known_start", "Footholds"),
    "rough.map_height_bias": ("constraints[{i}].map_height_bias", "Footholds"),
}
# the list each tag lives in, and the tag an untagged item of that list is (the first member)
LISTS = {"Velocity": "tasks", "Planner": "tasks", "Servo": "tasks", "Drive": "tasks",
         "Mission": "tasks",
         "MarkerFeatures": "perception", "StereoTsdf": "perception", "Footholds": "constraints"}
UNTAGGED = {"tasks": "Velocity", "perception": "MarkerFeatures", "constraints": "Footholds"}



def tag_of(item) -> str | None:
    """The tag of a list item of the raw YAML data (its union member's name)."""
    if isinstance(item, dict) and "_tag" in item:
        return str(item["_tag"]).lstrip("!")
    return None


def resolve_key(data: dict, key: str) -> str:
    """The key's path in the schema: ``key`` itself, or where an old key's field is now."""
    head = key.split(".")[0].split("[")[0]
    if head in {f.name for f in dc.fields(S.Scenario)}:
        return key
    for old in sorted(ALIASES, key=len, reverse=True):
        exact = not old.endswith(".")
        if (exact and (key == old or key.startswith(old + ".") or key.startswith(old + "["))) \
                or (not exact and key.startswith(old)):
            new, tag = ALIASES[old]
            if tag is not None:
                new = new.format(i=_index_of(data, tag, key))
            return new + key[len(old):]
    return key  # unknown: the path check names it


def _index_of(data: dict, tag: str, key: str) -> int:
    lst = LISTS[tag]
    items = data.get(lst)
    if items is None:  # the field's default
        items = [{}] if lst == "tasks" else []
    for i, item in enumerate(items):
        if (tag_of(item) or UNTAGGED[lst]) == tag:
            return i
    raise ValueError(f"--set {key}: this scenario has no !{tag} in its {lst} (its {lst}: "
                     f"{', '.join('!' + (tag_of(x) or UNTAGGED[lst]) for x in items) or 'none'})")


def union_member(tp, item):
    """The schema type of a list item or field of union type ``tp`` in the raw data."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) is not typing.Union or not args:
        return tp
    tag = tag_of(item)
    if tag is None:
        return args[0]
    for a in args:
        if getattr(a, "__name__", None) == tag:
            return a
    raise ValueError(f"unknown tag !{tag} (one of {', '.join('!' + a.__name__ for a in args)})")


def normalize_tags(data: dict) -> dict:
    """The raw data with the tags of one-member unions removed: ``constraints`` holds
    ``!Footholds`` items, and a union of one type is that type to the YAML reader, which knows
    no tag for it (a tag naming another type is an error)."""
    for name, tp in field_types(S.Scenario).items():
        args = typing.get_args(tp)
        if typing.get_origin(tp) is not list or not args:
            continue
        member = args[0]
        if typing.get_origin(member) is typing.Union or not dc.is_dataclass(member):
            continue
        for i, item in enumerate(data.get(name) or []):
            tag = tag_of(item)
            if tag is None:
                continue
            if tag != member.__name__:
                raise ValueError(f"{name}[{i}]: unknown tag !{tag} (a {name} item is "
                                 f"!{member.__name__})")
            del item["_tag"]
    return data


def field_types(schema) -> dict:
    try:
        return typing.get_type_hints(schema)
    except Exception:  # noqa: BLE001  (an annotation that does not resolve: as written)
        return {f.name: f.type for f in dc.fields(schema)}


def check_path(data: dict, dotted: str) -> None:
    """Raise ValueError if ``dotted`` names no field of the scenario schema (union members by
    the data's tags; a field that is not a list indexed)."""
    node, raw = S.Scenario, data
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        base, indices = key_part(dotted, part)
        node = union_member(node, raw)
        if not (isinstance(node, type) and dc.is_dataclass(node)):
            raise ValueError(f"unknown scenario key {dotted!r}: {'.'.join(parts[:i])} has no fields")
        types = field_types(node)
        if base not in types:
            raise ValueError(f"unknown scenario key {dotted!r} (no field {base!r} in "
                             f"{node.__name__}; fields: {', '.join(types)})")
        node = types[base]
        raw = raw.get(base) if isinstance(raw, dict) else None
        for k in indices:
            if typing.get_origin(node) is not list:
                raise ValueError(f"bad scenario key {dotted!r}: {base} is not a list (no [{k}])")
            node = typing.get_args(node)[0]
            raw = raw[k] if isinstance(raw, list) and k < len(raw) else None


def field_type(data: dict, dotted: str):
    """The schema type of the field ``dotted`` names (checked by :func:`check_path`; union
    members by the data's tags)."""
    node, raw = S.Scenario, data
    for part in dotted.split("."):
        base, indices = key_part(dotted, part)
        node = field_types(union_member(node, raw))[base]
        raw = raw.get(base) if isinstance(raw, dict) else None
        for k in indices:
            node = typing.get_args(node)[0]
            raw = raw[k] if isinstance(raw, list) and k < len(raw) else None
        node = union_member(node, raw)
    return node


def default_data(schema, name: str):
    """The plain YAML data of field ``name``'s default (a config block: {} or its tagged
    default, the reader fills in the rest)."""
    f = next(f for f in dc.fields(schema) if f.name == name)
    if f.default is not dc.MISSING:
        value = f.default
    elif f.default_factory is not dc.MISSING:
        value = f.default_factory()
    else:
        return {}

    def plain(v):
        if dc.is_dataclass(v):
            return {"_tag": "!" + type(v).__name__} if name in ("robot", "tasks", "perception",
                                                                "constraints") else {}
        return v

    if isinstance(value, list):
        return [plain(v) for v in value]
    return plain(value)


def set_path(data: dict, dotted: str, value) -> None:
    """Set ``dotted`` (checked by :func:`check_path`) to ``value`` in the scenario's YAML data;
    a field the data leaves out starts from its default. Raises ValueError for an index out of
    range (naming the list and its length)."""
    steps = []
    for part in dotted.split("."):
        base, indices = key_part(dotted, part)
        steps.append(("field", base))
        steps += [("index", k) for k in indices]
    node, node_schema, label = data, S.Scenario, ""
    for n, (what, k) in enumerate(steps):
        last = n == len(steps) - 1
        node_schema = union_member(node_schema, node)
        if what == "field":
            if not isinstance(node, dict):
                raise ValueError(f"--set {dotted}: {label or 'the scenario'} is not a mapping "
                                 f"in the scenario (it is {node!r})")
            label = f"{label}.{k}" if label else k
            if last:
                node[k] = value
                return
            is_dc = isinstance(node_schema, type) and dc.is_dataclass(node_schema)
            if k not in node or node[k] is None:
                node[k] = default_data(node_schema, k) if is_dc else {}
            node_schema = field_types(node_schema).get(k) if is_dc else None
            node = node[k]
        else:
            if not isinstance(node, list):
                raise ValueError(f"--set {dotted}: {label} is not a list in the scenario "
                                 f"(it is {node!r})")
            if k >= len(node):
                raise ValueError(f"--set {dotted}: {label} has {len(node)} element"
                                 f"{'' if len(node) == 1 else 's'}, no [{k}] (set the whole "
                                 f"list: {label}=[...])")
            label = f"{label}[{k}]"
            if last:
                node[k] = value
                return
            args = typing.get_args(node_schema)
            node_schema = args[0] if args else None
            node = node[k]


def key_part(dotted: str, part: str) -> tuple[str, list[int]]:
    """``force[1]`` -> ("force", [1]); raises ValueError naming ``dotted``."""
    m = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*((?:\[[^\]]*\]\s*)*)", part)
    if not m:
        raise ValueError(f"bad scenario key {dotted!r}: {part!r} is not a field name "
                         f"(with [i] indices)")
    indices = []
    for raw in re.findall(r"\[([^\]]*)\]", m.group(2)):
        if not raw.strip().isdigit():
            raise ValueError(f"bad scenario key {dotted!r}: [{raw}] is not an index "
                             f"(0, 1, ...)")
        indices.append(int(raw))
    return m.group(1), indices


# ----------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------
def non_finite(scenario: S.Scenario):
    """(dotted key, value) of every NaN in the scenario, and of every infinite number among
    its own fields (duration, the pushes, the initial pose: not inside a block, whose own
    checks judge an infinite bound: a velocity task's stop_time of .inf is never)."""
    def visit(value, key, inf_ok):
        if dc.is_dataclass(value) and not isinstance(value, type):
            for f in dc.fields(value):
                yield from visit(getattr(value, f.name), f"{key}.{f.name}", inf_ok)
        elif isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                yield from visit(v, f"{key}[{i}]", inf_ok)
        elif isinstance(value, float) and (math.isnan(value)
                                           or (math.isinf(value) and not inf_ok)):
            yield key, value

    blocks = ("walking", "robot", "scene", "perception", "tasks", "constraints")
    for f in dc.fields(scenario):
        yield from visit(getattr(scenario, f.name), f.name, f.name in blocks)


def _positive(label: str, v) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise ValueError(f"{label} must be a positive number, got {v!r}")


def validate(sc: S.Scenario) -> None:
    """Raise ValueError (one line naming the key and the allowed range) for a scenario that
    cannot run."""
    for key, v in non_finite(sc):
        raise ValueError(f"{key} must be a finite number, got {v!r}")
    for name in ("duration", "control_period"):
        _positive(name, getattr(sc, name))
    sc.walking.validate()
    ratio = sc.walking.sampling_period / sc.control_period
    if abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(f"control_period {sc.control_period} must divide "
                         f"walking.sampling_period {sc.walking.sampling_period}")
    if len(sc.initial_com) != 2:
        raise ValueError(f"initial_com must be (x, y), got {sc.initial_com!r}")
    for i, p in enumerate(sc.pushes):
        if len(p.force) != 2 or p.duration <= 0:
            raise ValueError(f"pushes[{i}] needs a finite force (fx, fy) and a positive "
                             f"duration, got {p!r}")
        if p.t < 0:
            raise ValueError(f"pushes[{i}].t must not be negative, got {p.t!r}")
    order = sorted(range(len(sc.pushes)), key=lambda i: sc.pushes[i].t)
    for i, j in zip(order[:-1], order[1:]):
        a, b = sc.pushes[i], sc.pushes[j]
        if a.t + a.duration > b.t + 1e-12:
            raise ValueError(f"pushes[{i}] (t = {a.t:g} for {a.duration:g} s) and pushes[{j}] "
                             f"(t = {b.t:g}) overlap: one push at a time")
    # the robot
    robot = sc.robot
    _positive("robot.fall_distance", robot.fall_distance)
    if isinstance(robot, S.Humanoid):
        _positive("robot.plant_time_step", robot.plant_time_step)
        _positive("robot.controller_period", robot.controller_period)
        if not (-30.0 <= robot.neck_tilt_deg <= 45.0):
            raise ValueError(f"robot.neck_tilt_deg must be within the neck's limits "
                             f"[-30, 45] deg, got {robot.neck_tilt_deg}")
    # the scene
    scene = sc.scene
    if scene.terrain not in S.TERRAINS:
        raise ValueError(f"scene.terrain must be one of {', '.join(S.TERRAINS)}, "
                         f"got {scene.terrain!r}")
    if scene.terrain == "stairs" and (scene.stairs.count < 1 or scene.stairs.rise <= 0
                                      or scene.stairs.run <= 0):
        raise ValueError(f"scene.stairs needs count >= 1 and positive rise/run, got {scene.stairs}")
    for i, o in enumerate(scene.objects):
        if len(o.position) != 2 or len(o.size) != 3 or min(o.size) <= 0:
            raise ValueError(f"scene.objects[{i}] needs position (x, y) and a positive size "
                             f"(3), got {o}")
    for i, p in enumerate(scene.posters):
        if len(p.center) != 3:
            raise ValueError(f"scene.posters[{i}].center must be (x, y, z), got {p.center!r}")
        _positive(f"scene.posters[{i}].size", p.size)
    for i, iv in enumerate(scene.occlusions):
        if len(iv) != 2 or not iv[0] < iv[1]:
            raise ValueError(f"scene.occlusions[{i}] must be [t0, t1] with t0 < t1, got {iv!r}")
    for i, ob in enumerate(scene.obstacles):
        if len(ob.center) != 2 or not ob.radius > 0:
            raise ValueError(f"scene.obstacles[{i}] needs a center (x, y) and a positive "
                             f"radius, got {ob!r}")
    # perception, tasks, constraints: one of each kind at most
    for label, items in (("perception", sc.perception), ("tasks", sc.tasks),
                         ("constraints", sc.constraints)):
        kinds = [type(x).__name__ for x in items]
        dup = sorted({k for k in kinds if kinds.count(k) > 1})
        if dup:
            raise ValueError(f"{label} has two !{dup[0]}: one of each at most")
        for i, item in enumerate(items):
            try:
                check = getattr(item, "validate", None)
                if check is not None:
                    check()
            except ValueError as exc:
                raise ValueError(f"{label}[{i}] (!{type(item).__name__}): {exc}") from None
