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
import types
import typing

from vbdrake import validation as check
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


def describe(tp) -> str:
    """What a value of schema type ``tp`` is, for an error message."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        text = (f"a mapping, tagged one of {', '.join('!' + a.__name__ for a in members)}"
                if len(members) > 1 and all(dc.is_dataclass(a) for a in members)
                else " or ".join(describe(a) for a in members))
        return text + (" or null" if type(None) in args else "")
    if origin is list:
        return f"a list ([...]), each {describe(args[0])}" if args else "a list ([...])"
    if dc.is_dataclass(tp):
        names = [f.name for f in dc.fields(tp)]
        more = ", ..." if len(names) > 4 else ""
        return f"a mapping of {tp.__name__}'s fields ({{{', '.join(names[:4])}{more}}})"
    return {float: "a number", int: "an integer", bool: "true or false",
            str: "a string"}.get(tp, getattr(tp, "__name__", str(tp)))


class ShapeError(ValueError):
    """The raw data has a scalar where the schema has a block or a list (names the key)."""


def check_shapes(data, schema=S.Scenario, label: str = "") -> None:
    """Raise ShapeError (a ValueError) naming the key where the raw YAML data has no mapping
    where the schema has a block (a dataclass, a tagged union member) or no list where it has
    a list. (The YAML reader would otherwise build a block from a scalar: ``robot: 5`` as
    ``Reduced(closed_loop=5)``.) Scalars are the reader's to check."""
    origin, args = typing.get_origin(schema), typing.get_args(schema)
    where = label or "the scenario"
    if origin in (typing.Union, types.UnionType):
        if data is None and type(None) in args:
            return
        members = [a for a in args if a is not type(None)]
        if not any(dc.is_dataclass(a) for a in members):
            return
        if not isinstance(data, dict):
            raise ShapeError(f"{where} must be {describe(schema)}, got {data!r}")
        try:
            member = union_member(typing.Union[tuple(members)], data)
        except ValueError as exc:
            raise ShapeError(f"{where}: {exc}") from None
        check_shapes(data, member, label)
    elif origin is list:
        if not isinstance(data, list):
            raise ShapeError(f"{where} must be {describe(schema)}, got {data!r}")
        for i, item in enumerate(data):
            check_shapes(item, args[0] if args else None, f"{label}[{i}]")
    elif isinstance(schema, type) and dc.is_dataclass(schema):
        if not isinstance(data, dict):
            raise ShapeError(f"{where} must be {describe(schema)}, got {data!r}")
        hints = field_types(schema)
        for k, value in data.items():
            if k in hints:
                check_shapes(value, hints[k], f"{label}.{k}" if label else str(k))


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


MAX_SCENE_HEIGHT = 3.0  # m: the top of the stairs and of the objects (the TSDF's box)
MAX_SCENE_ITEMS = 100  # objects, posters, obstacles


def validate(sc: S.Scenario) -> None:
    """Raise ValueError (one line naming the key and the allowed range) for a scenario that
    cannot run, or one past a run's budgets: at most ``MAX_DURATION`` simulated,
    ``MAX_LOG_SAMPLES`` logged, a TSDF of at most ``MAX_VOXELS`` (checked before anything is
    allocated); the blocks' own bounds are their ``validate``'s."""
    for key, val in non_finite(sc):
        raise ValueError(f"{key} must be a finite number, got {val!r}")
    check.number("duration", sc.duration, 0.0, check.MAX_DURATION, lo_open=True, unit="s")
    check.number("control_period", sc.control_period, 1e-4, 1.0, unit="s")
    if sc.duration < sc.control_period:
        raise ValueError(f"duration {sc.duration:g} s must be at least one control_period "
                         f"({sc.control_period:g} s)")
    samples = sc.duration / sc.control_period
    if samples > check.MAX_LOG_SAMPLES:
        raise ValueError(f"duration {sc.duration:g} s at control_period {sc.control_period:g} s "
                         f"logs {samples:.3g} samples, more than {check.MAX_LOG_SAMPLES:.3g}: "
                         f"shorten the duration or lengthen the control_period")
    check.integer("seed", sc.seed, 0, 2**32 - 1)
    big = check.MAX_COORDINATE
    check.numbers("initial_com", sc.initial_com, 2, -big, big, unit="m", what="x, y")
    check.number("initial_yaw", sc.initial_yaw, -2 * math.pi, 2 * math.pi, unit="rad")
    sc.walking.validate()
    if sc.control_period > sc.walking.sampling_period:
        raise ValueError(f"control_period {sc.control_period:g} s must divide "
                         f"walking.sampling_period {sc.walking.sampling_period:g} s")
    ratio = sc.walking.sampling_period / sc.control_period
    if abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(f"control_period {sc.control_period} must divide "
                         f"walking.sampling_period {sc.walking.sampling_period}")
    check.length("pushes", sc.pushes)
    for i, p in enumerate(sc.pushes):
        check.number(f"pushes[{i}].t", p.t, 0.0, check.MAX_DURATION, unit="s")
        check.number(f"pushes[{i}].duration", p.duration, 0.0, check.MAX_DURATION,
                     lo_open=True, unit="s")
        check.numbers(f"pushes[{i}].force", p.force, 2, -MAX_FORCE, MAX_FORCE, unit="N",
                      what="fx, fy")
    order = sorted(range(len(sc.pushes)), key=lambda i: sc.pushes[i].t)
    for i, j in zip(order[:-1], order[1:]):
        a, b = sc.pushes[i], sc.pushes[j]
        if a.t + a.duration > b.t + 1e-12:
            raise ValueError(f"pushes[{i}] (t = {a.t:g} for {a.duration:g} s) and pushes[{j}] "
                             f"(t = {b.t:g}) overlap: one push at a time")
    # the robot
    robot = sc.robot
    check.number("robot.fall_distance", robot.fall_distance, 0.01, 10.0, unit="m")
    if isinstance(robot, S.Humanoid):
        check.number("robot.plant_time_step", robot.plant_time_step, 1e-4, 0.01, unit="s")
        check.number("robot.controller_period", robot.controller_period, 1e-4, 0.01, unit="s")
        check.number("robot.neck_tilt_deg", robot.neck_tilt_deg, -30.0, 45.0,
                     unit="deg (the neck's limits)")
    else:
        check.boolean("robot.closed_loop", robot.closed_loop)
    robot.camera.validate()
    if isinstance(robot, S.Reduced):  # its camera follows the CoM (the humanoid's: its head)
        h = sc.walking.com_height + robot.camera.mount_z
        if not 0.0 < h <= MAX_SCENE_HEIGHT:
            raise ValueError(f"robot.camera.mount_z {robot.camera.mount_z:g} m puts the camera "
                             f"{h:g} m above the floor (walking.com_height + mount_z): it must "
                             f"be in (0, {MAX_SCENE_HEIGHT:g}] m")
    _validate_scene(sc.scene)
    # perception, tasks, constraints: one of each kind at most
    for label, items in (("perception", sc.perception), ("tasks", sc.tasks),
                         ("constraints", sc.constraints)):
        kinds = [type(x).__name__ for x in items]
        dup = sorted({k for k in kinds if kinds.count(k) > 1})
        if dup:
            raise ValueError(f"{label} has two !{dup[0]}: one of each at most")
        if label == "tasks" and len(items) > 1:
            raise ValueError(f"tasks has {', '.join('!' + k for k in kinds)}: one task at most "
                             f"(each drives the walk: the reference velocity or its slot in "
                             f"the generator)")
        for i, item in enumerate(items):
            try:
                item_check = getattr(item, "validate", None)
                if item_check is not None:
                    item_check()
                _validate_with_scenario(sc, item)
            except ValueError as exc:
                raise ValueError(f"{label}[{i}] (!{type(item).__name__}): {exc}") from None
    _validate_combination(sc)


MAX_FORCE = 1e4  # N, each component of a push
MAX_FOOTHOLD_POINTS = 1_000_000  # sole samples x offsets of one foothold search (its arrays)


def _validate_scene(scene: S.Scene) -> None:
    from vbdrake.perception.scenes import TEXTURES

    big = check.MAX_COORDINATE
    check.choice("scene.terrain", scene.terrain, S.TERRAINS)
    check.length("scene.objects", scene.objects, MAX_SCENE_ITEMS)
    for i, o in enumerate(scene.objects):
        key = f"scene.objects[{i}]"
        check.numbers(f"{key}.position", o.position, 2, -big, big, unit="m", what="x, y")
        check.number(f"{key}.z", o.z, -1.0, MAX_SCENE_HEIGHT, unit="m")
        check.numbers(f"{key}.size", o.size, 3, 0.001, 10.0, unit="m",
                      what="length, width, height")
        if o.z + o.size[2] > MAX_SCENE_HEIGHT:
            raise ValueError(f"{key}: its top (z + size[2] = {o.z + o.size[2]:g} m) must be at "
                             f"most {MAX_SCENE_HEIGHT:g} m")
        check.number(f"{key}.yaw_deg", o.yaw_deg, -360.0, 360.0, unit="deg")
        check.choice(f"{key}.texture", o.texture, list(TEXTURES))
    st = scene.stairs
    check.integer("scene.stairs.count", st.count, 1, 100)
    check.number("scene.stairs.rise", st.rise, 0.001, 1.0, unit="m")
    check.number("scene.stairs.run", st.run, 0.01, 10.0, unit="m")
    check.number("scene.stairs.start", st.start, -big, big, unit="m")
    check.number("scene.stairs.width", st.width, 0.01, 10.0, unit="m")
    check.nonnegative("scene.stairs.top_run", st.top_run, 100.0, unit="m")
    if st.count * st.rise > MAX_SCENE_HEIGHT:
        raise ValueError(f"scene.stairs: count x rise ({st.count} x {st.rise:g} m) must be at "
                         f"most {MAX_SCENE_HEIGHT:g} m")
    check.length("scene.posters", scene.posters, MAX_SCENE_ITEMS)
    for i, p in enumerate(scene.posters):
        key = f"scene.posters[{i}]"
        check.numbers(f"{key}.center", p.center, 3, -big, big, unit="m", what="x, y, z")
        check.number(f"{key}.yaw", p.yaw, -2 * math.pi, 2 * math.pi, unit="rad")
        check.number(f"{key}.size", p.size, 0.01, 10.0, unit="m")
        check.number(f"{key}.marker_fraction", p.marker_fraction, 0.1, 1.0)
        check.integer(f"{key}.marker_id", p.marker_id, 0, 49, unit="(ArUco 4x4_50)")
        check.number(f"{key}.thickness", p.thickness, 0.001, 1.0, unit="m")
    check.length("scene.occlusions", scene.occlusions)
    for i, iv in enumerate(scene.occlusions):
        check.numbers(f"scene.occlusions[{i}]", iv, 2, 0.0, check.MAX_DURATION, unit="s",
                      what="t0, t1")
        if not iv[0] < iv[1]:
            raise ValueError(f"scene.occlusions[{i}] must be [t0, t1] with t0 < t1, got {iv!r}")
    check.length("scene.obstacles", scene.obstacles, MAX_SCENE_ITEMS)
    for i, ob in enumerate(scene.obstacles):
        check.numbers(f"scene.obstacles[{i}].center", ob.center, 2, -big, big, unit="m",
                      what="x, y")
        check.number(f"scene.obstacles[{i}].radius", ob.radius, 0.01, 100.0, unit="m")


def _validate_combination(sc: S.Scenario) -> None:
    """What the items need of each other and of the scene."""
    def index(items, kind):
        return next((i for i, x in enumerate(items) if isinstance(x, kind)), None)

    servo, markers = index(sc.tasks, S.Servo), index(sc.perception, S.MarkerFeatures)
    if servo is not None and markers is None:
        raise ValueError(f"tasks[{servo}] (!Servo) needs !MarkerFeatures perception (its "
                         f"features): add perception: [!MarkerFeatures {{}}]")
    if markers is not None and not sc.scene.posters:
        raise ValueError(f"perception[{markers}] (!MarkerFeatures) detects the scene's first "
                         f"poster, and scene.posters is empty")
    if servo is not None and sc.is_humanoid and sc.tasks[servo].scheme != "coupled":
        raise ValueError(f"tasks[{servo}] (!Servo): the humanoid runs the coupled scheme, got "
                         f"scheme {sc.tasks[servo].scheme!r}")
    footholds = index(sc.constraints, S.Footholds)
    if footholds is not None and index(sc.perception, S.StereoTsdf) is None:
        raise ValueError(f"constraints[{footholds}] (!Footholds) needs a height map: add "
                         f"!StereoTsdf perception")
    if sc.scene.occlusions and not sc.scene.posters:
        raise ValueError("scene.occlusions hide the first poster, and scene.posters is empty")


def _validate_with_scenario(sc: S.Scenario, item) -> None:
    """What an item's own validate cannot judge: its fit with the rest of the scenario."""
    if isinstance(item, S.StereoTsdf):
        width = sc.robot.camera.width
        if item.min_disparity + item.num_disparities >= width:
            raise ValueError(f"min_disparity + num_disparities ({item.min_disparity} + "
                             f"{item.num_disparities}) must be under the image width "
                             f"robot.camera.width {width} px")
        _tsdf_budget(sc, item)
    elif isinstance(item, S.Footholds):
        foot = sc.walking.foot
        nx, ny = (max(2, math.ceil((size + 2 * item.edge_margin) / item.sample_spacing) + 1)
                  for size in (foot.length, foot.width))
        offsets = math.floor(2 * item.search / item.search_step) + 1
        points = offsets * nx * ny
        if points > MAX_FOOTHOLD_POINTS:
            raise ValueError(f"a foothold search of {offsets} offsets (2 search / search_step) "
                             f"x {nx * ny} sole samples (walking.foot grown by edge_margin, every "
                             f"sample_spacing) is {points:.3g} points, more than "
                             f"{MAX_FOOTHOLD_POINTS:.3g}: raise sample_spacing or search_step, "
                             f"or shrink search")
        swing = item.horizontal_delay + item.horizontal_early
        if not swing < sc.walking.single_support:
            raise ValueError(f"horizontal_delay + horizontal_early ({swing:g} s) must be under "
                             f"walking.single_support {sc.walking.single_support:g} s")
    elif isinstance(item, S.Planner):
        c, ext = item.center(), item.grid_extent
        centre = ("planner.grid_center" if item.grid_center
                  else "midway between planner.landmark and planner.goal")
        for what, (x, y) in (("initial_com", sc.initial_com), ("planner.goal", item.goal)):
            if abs(x - c[0]) > ext or abs(y - c[1]) > ext:
                raise ValueError(f"{what} ({x:g}, {y:g}) is outside the planner's grid (centre "
                                 f"({c[0]:g}, {c[1]:g}), {centre}; half-side "
                                 f"planner.grid_extent {ext:g} m)")


def _tsdf_budget(sc: S.Scenario, cfg: S.StereoTsdf) -> None:
    """The TSDF's box at ``voxel_size`` must be at most MAX_VOXELS voxels, its height map at
    ``heightmap_cell`` at most MAX_CELLS cells: refused before anything is allocated."""
    if sc.is_humanoid:
        from vbdrake.terrain.experiment import map_bounds

        lo, hi = map_bounds(sc, cfg)
        keys = "map_length, map_half_width, volume_margin"
    else:
        from vbdrake.perception.experiment import volume_bounds

        lo, hi = volume_bounds(sc)
        keys = ("travel, max_depth, volume_margin; robot.camera.mount_x, mount_z, pitch, "
                "fov_y, width, height; walking.com_height")
    ext = [float(b - a) for a, b in zip(lo, hi)]
    voxels = math.prod(math.ceil(e / cfg.voxel_size) + 1 for e in ext)
    if voxels > check.MAX_VOXELS:
        raise ValueError(f"the TSDF's box of {ext[0]:.3g} x {ext[1]:.3g} x {ext[2]:.3g} m at "
                         f"voxel_size {cfg.voxel_size:g} m is {voxels:.3g} voxels, more than "
                         f"{check.MAX_VOXELS:.3g}: raise voxel_size or shrink the box ({keys})")
    cells = math.prod(math.ceil(e / cfg.heightmap_cell) + 1 for e in ext[:2])
    if cells > check.MAX_CELLS:
        raise ValueError(f"the height map of {ext[0]:.3g} x {ext[1]:.3g} m at heightmap_cell "
                         f"{cfg.heightmap_cell:g} m is {cells:.3g} cells, more than "
                         f"{check.MAX_CELLS:.3g}: raise heightmap_cell or shrink the box "
                         f"({keys})")
