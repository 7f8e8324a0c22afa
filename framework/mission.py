"""Mission files: YAML, loaded safely, validated by pydantic, errors located to file/line/field."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from covplan.errors import CovplanError, MissionError
from covplan.interfaces import Options
from covplan.registry import Registry
from covplan.yamlfile import clean_loc, field_path, located_error, read_yaml

Point = tuple[float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class AreaSpec(_Strict):
    """Where the area comes from (inline polygon or a file) and how it is prepared."""

    polygon: list[Point] | None = Field(None, description="outer boundary vertices, metres (or in 'crs')")
    holes: list[list[Point]] = Field(default_factory=list, description="obstacle rings inside the boundary")
    file: str | None = Field(
        None, description="GeoJSON, WKT or ROS map_server YAML, relative to the mission file"
    )
    crs: str | None = Field(
        None,
        description="CRS of the area's and the start's coordinates: an EPSG code (32632, 'EPSG:4326') or a "
        "PROJ string, (x, y) = (easting, northing) or (lon, lat); default: a GeoJSON's own (RFC 7946: "
        "lon/lat), else metres. Lon/lat is planned in a local transverse Mercator frame",
    )
    feature: str | int | None = Field(
        None, description="which feature of a GeoJSON collection: its properties.id/name, or its index"
    )
    repair: bool = Field(False, description="repair an invalid polygon (shapely make_valid) and report what changed")
    simplify_tolerance: float = Field(0.10, ge=0, description="Douglas-Peucker tolerance, metres")
    simplify: Literal["douglas_peucker", "inside"] = Field(
        "douglas_peucker", description="'douglas_peucker' (the paper's): chords may cut across a wall's dents as "
        "often as off its bulges, and the route is cut where it then comes too near the real walls; 'inside': "
        "one-sided, the simplified area keeps within the given one (a fifth of the tolerance aside): fewer cuts "
        "and turns, but the pockets its chords cut off the free space go unswept. Either way the route keeps "
        "the robot's footprint inside the area as given, and coverage is measured on the area as given")
    # occupancy-grid maps
    unknown_as_obstacle: bool = Field(True, description="treat unknown map cells as obstacles")
    min_hole_area: float = Field(
        0.02, ge=0, description="obstacles smaller than this (m^2) make no cells of their own: noise specks, "
        "table legs (see 'specks')")
    specks: Literal["avoid", "ignore"] = Field(
        "avoid", description="the obstacles under min_hole_area: 'avoid' keeps the sweeps and transits clear "
        "of them (a real robot would hit them), 'ignore' sweeps over them as if free (map noise; a shorter "
        "route that the online guard may then have to cut)")
    min_component_area: float = Field(1.0, ge=0, description="drop free specks smaller than this (m^2)")
    clean_radius: float = Field(0.1, ge=0, description="morphological opening of free space, metres")
    erode: float = Field(0.0, ge=0, description="shrink the free space by this much (e.g. robot radius)")

    @field_validator("crs", mode="before")
    @classmethod
    def _known_crs(cls, v: Any) -> Any:
        if v is None:
            return v
        from pydantic_core import PydanticCustomError

        from covplan.frames import FrameError, normalise_crs

        if isinstance(v, bool) or not isinstance(v, int | str):
            raise PydanticCustomError("crs", "give an EPSG code (e.g. 32632 or 'EPSG:32632') or a PROJ string")
        try:
            return normalise_crs(v)
        except FrameError as exc:
            raise PydanticCustomError("crs", str(exc).replace("{", "(").replace("}", ")")) from None

    @model_validator(mode="after")
    def _one_source(self) -> AreaSpec:
        if (self.polygon is None) == (self.file is None):
            raise ValueError("give exactly one of 'polygon' or 'file'")
        if self.file is not None and self.holes:
            raise ValueError("'holes' go with an inline 'polygon', not with 'file'")
        return self


class StageSpec(BaseModel):
    """A stage: which plugin, an optional named preset of its options, plus options of its own
    (validated against the plugin's ``Params``; explicit options override the preset's)."""

    model_config = ConfigDict(extra="allow")
    plugin: str
    preset: str | None = Field(None, description="a named option set of the plugin (covplan plugins lists them)")


class RobotSpec(StageSpec):
    """The robot: plugin, swath and footprint, plus the plugin's own options."""

    plugin: str = "simulated"
    coverage_width: float = Field(0.5, gt=0, description="swath width, metres")
    sweep_spacing: float | None = Field(None, gt=0, description="distance between sweeps; default coverage_width")
    radius: float = Field(0.17, ge=0, description="footprint radius, metres (Create 2: 0.17)")
    margin: float = Field(
        0.05, ge=0, description="kept beyond the radius from walls and obstacles by turns, transits and the "
        "route as driven (metres): the pose and following error of a real robot. More closes passages "
        "sooner; less lets the guard stop the robot in them")
    world: AreaSpec | None = Field(None, description="the true world for simulators; default the area")

    @property
    def spacing(self) -> float:
        return self.sweep_spacing if self.sweep_spacing is not None else self.coverage_width


class OnlineSpec(_Strict):
    """Settings of the closed loop (``covplan run``)."""

    dt: float = Field(0.05, gt=0, description="control period, seconds")
    scan_period: float = Field(0.2, gt=0, description="seconds between SLAM corrections")
    max_duration: float = Field(3600.0, gt=0, description="simulated-time budget, seconds")
    max_distance: float | None = Field(None, gt=0, description="driven-distance budget, metres")
    coverage_target: float = Field(1.0, gt=0, le=1.0, description="stop once this ratio is covered")
    coverage_resolution: float = Field(0.05, gt=0, description="coverage grid cell, metres")
    deviation_tolerance: float = Field(0.5, gt=0, description="re-join or re-plan beyond this cross-track error")
    area_update_interval: float = Field(10.0, gt=0, description="seconds between dynamic area updates")
    epsilon_th: float | None = Field(None, gt=0, description="area-error threshold m^2; default avg sweep x radius")
    replan: bool = Field(True, description="re-plan on area error, blocked path or large deviation")
    max_replans: int = Field(
        20, ge=0, description="give up after this many re-plans that gained no coverage (re-plans that "
        "make progress are not counted)")
    replan_min_interval: float = Field(5.0, ge=0, description="seconds between two re-plans at least")
    block_check_distance: float = Field(1.0, gt=0, description="metres of path ahead checked against the SLAM map")
    coverage_correction: bool = Field(True, description="shift each sweep sideways toward uncovered area (delta-A)")
    correction_offsets: list[float] = Field(
        default_factory=lambda: [-0.1, -0.05, 0.0, 0.05, 0.1], description="lateral offsets tried, metres"
    )
    return_to_start: bool = Field(False, description="end the route back at the start (loop-closure check)")
    wall_reference: bool = Field(
        True, description="steer by the SLAM pose corrected across the mapped walls each scan measures"
    )
    guard: bool = Field(
        True, description="refuse forward motion into mapped walls or unexplained SLAM obstacles (robot radius)"
    )


SINGLE_STAGES = ("decomposition", "pattern", "stitching", "transit", "slam", "controller")
STAGE_KINDS = {**{k: k for k in SINGLE_STAGES}, "robot": "robot"}
_ROBOT_CORE_KEYS = set(RobotSpec.model_fields) - {"plugin", "preset"}


class Mission(_Strict):
    """A whole mission: area, start, robot and one plugin per stage."""

    name: str = Field(..., pattern=r"^[A-Za-z0-9_.\-]+$")
    seed: int = 0
    area: AreaSpec
    start: Point | None = Field(
        None, description="start point, in the area's coordinates (its 'crs'); default the first boundary vertex"
    )
    robot: RobotSpec = Field(default_factory=RobotSpec)
    decomposition: StageSpec = Field(default_factory=lambda: StageSpec(plugin="auto"))
    pattern: StageSpec = Field(default_factory=lambda: StageSpec(plugin="boustrophedon"))
    stitching: StageSpec = Field(default_factory=lambda: StageSpec(plugin="modified_tsp"))
    transit: StageSpec = Field(default_factory=lambda: StageSpec(plugin="visibility"))
    slam: StageSpec = Field(default_factory=lambda: StageSpec(plugin="odometry"))
    controller: StageSpec = Field(default_factory=lambda: StageSpec(plugin="pure_pursuit"))
    online: OnlineSpec = Field(default_factory=OnlineSpec)

    _source: Path | None = PrivateAttr(None)
    _lines: dict[tuple, int] = PrivateAttr(default_factory=dict)
    _params: dict[str, Options] = PrivateAttr(default_factory=dict)

    @field_validator("decomposition", "pattern", "stitching", "transit", "slam", "controller", mode="before")
    @classmethod
    def _stage_shorthand(cls, v: Any) -> Any:
        return {"plugin": v} if isinstance(v, str) else v

    @property
    def source(self) -> Path | None:
        """The mission file, if it came from one."""
        return self._source

    @property
    def base_dir(self) -> Path:
        return self._source.parent if self._source else Path.cwd()

    def params(self, stage: str) -> Options:
        """The validated options of the plugin chosen for ``stage``."""
        return self._params[stage]

    def stage(self, stage: str) -> StageSpec:
        return getattr(self, stage)

    def resolve_path(self, p: str) -> Path:
        path = Path(p).expanduser()
        return path if path.is_absolute() else self.base_dir / path

    def resolved(self, version: str) -> dict[str, Any]:
        """The mission with every default filled in, as written to ``mission.resolved.yaml``."""
        data = self.model_dump(mode="json", exclude={"robot"})
        data["area"] = self.area.model_dump(mode="json")
        if self.area.file:
            data["area"]["file"] = str(self.resolve_path(self.area.file))
        robot = self.robot.model_dump(mode="json", include=_ROBOT_CORE_KEYS)
        robot["plugin"] = self.robot.plugin
        if "robot" in self._params:  # plugin options never shadow the core robot keys
            opts = self._params["robot"].model_dump(mode="json")
            robot.update({k: v for k, v in opts.items() if k not in _ROBOT_CORE_KEYS})
        data["robot"] = robot
        for stage in SINGLE_STAGES:
            spec = {"plugin": self.stage(stage).plugin}
            if self.stage(stage).preset is not None:
                spec["preset"] = self.stage(stage).preset
            if stage in self._params:
                spec.update(self._params[stage].model_dump(mode="json"))
            data[stage] = spec
        data["covplan_version"] = version
        return data

    def line_of(self, loc: tuple) -> int | None:
        """The YAML line of the longest prefix of ``loc`` found in the file (1-based)."""
        for n in range(len(loc), -1, -1):
            if loc[:n] in self._lines:
                return self._lines[loc[:n]]
        return None


def load_mission(
    source: str | Path | dict[str, Any], registry: Registry | None = None
) -> Mission:
    """Load and validate a mission from a YAML file or a dict, including every plugin's options.

    :raises MissionError: naming the file, the YAML line and the field path.
    """
    if registry is None:
        from covplan.plugins import default_registry

        registry = default_registry()
    path: Path | None = None
    lines: dict[tuple, int] = {}
    if isinstance(source, dict):
        data = source
    else:
        path = Path(source)
        data, lines = read_yaml(path)
    if not isinstance(data, dict):
        raise MissionError("a mission file must be a YAML mapping (key: value)", file=path, line=1)
    try:
        mission = Mission.model_validate(data)
    except ValidationError as exc:
        raise located_error(exc, lines, path, lambda loc: _suggest(loc, data)) from None
    mission._source = path.resolve() if path else None
    mission._lines = lines
    _check_start(mission, path)
    _validate_plugins(mission, registry, path)
    return mission


def _check_start(mission: Mission, path: Path | None) -> None:
    """A start with a lon/lat area is (lon, lat) in degrees: refuse one that is not."""
    from covplan.frames import is_geographic

    crs = mission.area.crs
    if mission.start is None or crs is None or not is_geographic(crs):
        return
    lon, lat = mission.start
    if not (-180 <= lon <= 180 and -90 <= lat <= 90):
        raise MissionError(f"the area is lon/lat ({crs}), so the start is (lon, lat) in degrees; "
                           f"({lon:g}, {lat:g}) is not", file=path, line=mission.line_of(("start",)), field="start")


def _suggest(loc: tuple, data: dict[str, Any]) -> str:
    import difflib

    model: type[BaseModel] = Mission
    for part in loc[:-1]:
        field = model.model_fields.get(str(part))
        ann = getattr(field, "annotation", None) if field else None
        candidates = [a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type) and issubclass(a, BaseModel)]
        if not candidates:
            return ""
        model = candidates[0]
    close = difflib.get_close_matches(str(loc[-1]), list(model.model_fields), n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


def _validate_plugins(mission: Mission, registry: Registry, path: Path | None) -> None:
    """Check that each stage's plugin exists and that its options fit the plugin's Params."""
    for stage, kind in STAGE_KINDS.items():
        spec: StageSpec = mission.stage(stage)
        loc = (stage, "plugin")
        try:
            entry = registry.get(kind, spec.plugin)
        except CovplanError as exc:
            line = mission.line_of(loc) if (stage,) in mission._lines else None
            msg = str(exc) if line or path is None else f"{exc} (the default for '{stage}')"
            raise MissionError(msg, file=path, line=line, field=field_path(loc)) from None
        if stage == "robot":
            clash = sorted(set(entry.cls.Params.model_fields) & _ROBOT_CORE_KEYS)
            if clash:
                raise MissionError(
                    f"robot plugin '{spec.plugin}' declares option(s) {', '.join(clash)} that are core robot "
                    "keys; the plugin must rename them (a core key is read by every stage, an option by the plugin only)",
                    file=path, line=mission.line_of(loc), field=field_path(loc))
        options = dict(spec.model_extra or {})
        if spec.preset is not None:
            presets = entry.cls.presets
            if spec.preset not in presets:
                known = ", ".join(sorted(presets)) or "none"
                raise MissionError(f"plugin '{spec.plugin}' has no preset '{spec.preset}' (its presets: {known})",
                                   file=path, line=mission.line_of((stage, "preset")), field=f"{stage}.preset")
            options = {**presets[spec.preset], **options}
        try:
            mission._params[stage] = entry.cls.Params.model_validate(options)
        except ValidationError as exc:
            err = exc.errors()[0]
            oloc = (stage,) + clean_loc(tuple(err["loc"]))
            if err["type"] == "extra_forbidden":
                import difflib

                names = list(entry.cls.Params.model_fields)
                core = sorted(_ROBOT_CORE_KEYS) if stage == "robot" else []
                valid = ", ".join(names) or "none"
                msg = f"plugin '{spec.plugin}' has no option '{oloc[-1]}' (its options: {valid})"
                if core:
                    msg = f"unknown key '{oloc[-1]}': not a robot key ({', '.join(core)}) nor an option of " + msg[7:]
                close = difflib.get_close_matches(str(oloc[-1]), core + names, n=1)
                if close:
                    msg += f"; did you mean '{close[0]}'?"
            else:
                msg = f"plugin '{spec.plugin}': {err['msg']}"
            raise MissionError(msg, file=path, line=mission.line_of(oloc), field=field_path(oloc)) from None


def mission_schema(registry: Registry | None = None) -> dict[str, Any]:
    """The JSON Schema (2020-12) of mission files, generated from ``registry`` (default: every
    installed plugin).

    Each stage is one branch per plugin of its kind: ``plugin`` fixed to the plugin's name plus
    that plugin's options from its ``Params`` model (unknown options rejected, as the loader
    does), or the ``stage: name`` shorthand. The robot's branches add the core robot keys, and
    the default robot's branch does not require ``plugin``. Plugins whose extra is not installed
    keep their branch: a mission written for another machine still validates in an editor.
    """
    import copy

    if registry is None:
        from covplan.plugins import default_registry

        registry = default_registry()
    schema = Mission.model_json_schema()
    defs: dict[str, Any] = schema.setdefault("$defs", {})
    robot_def = defs.pop("RobotSpec")
    defs.pop("StageSpec", None)
    robot_core = {k: v for k, v in robot_def["properties"].items() if k not in ("plugin", "preset")}

    def options(entry) -> tuple[dict[str, Any], list[str], bool]:
        prefix = f"{entry.kind}.{entry.name}."
        sub = entry.cls.Params.model_json_schema(ref_template=f"#/$defs/{prefix}{{model}}")
        for name, d in sub.pop("$defs", {}).items():
            defs[prefix + name] = d
        config = entry.cls.Params.model_config
        closed = config.get("extra", "ignore") == "forbid"
        props = dict(sub.get("properties", {}))
        if config.get("populate_by_name") or config.get("validate_by_name"):  # both spellings load
            for fname, f in entry.cls.Params.model_fields.items():
                if f.alias and f.alias != fname and f.alias in props:
                    props.setdefault(fname, props[f.alias])
        return props, list(sub.get("required", [])), closed

    for stage, kind in STAGE_KINDS.items():
        field = Mission.model_fields[stage]
        default = field.default_factory().plugin if field.default_factory else None  # type: ignore[call-arg]
        branches: list[dict[str, Any]] = []
        names = []
        for entry in registry.entries():
            if entry.kind != kind:
                continue
            names.append(entry.name)
            props, required, closed = options(entry)
            if stage == "robot":  # plugin options never shadow the core robot keys
                props = {**copy.deepcopy(robot_core), **{k: v for k, v in props.items() if k not in robot_core}}
            presets = sorted(getattr(entry.cls, "presets", None) or {})
            if presets:
                props = {"preset": {"enum": presets, "description": "a named option set of the plugin; "
                                    "options given beside it override the preset's"}, **props}
            branch: dict[str, Any] = {
                "title": f"{kind} plugin '{entry.name}'",
                "description": entry.description + (
                    "" if not entry.extra else f" (needs the '{entry.extra}' extra: {entry.install_hint})"),
                "type": "object",
                "properties": {"plugin": {"const": entry.name}, **props,
                               "preset": {"enum": sorted(entry.cls.presets),
                                          "description": "a named set of this plugin's options"}},
                "required": ([] if entry.name == default and stage == "robot" else ["plugin"]) + required,
            }
            if closed:
                branch["additionalProperties"] = False
            branches.append(branch)
        if stage != "robot":  # the loader's `stage: name` shorthand
            branches.insert(0, {"type": "string", "enum": names, "description": f"the {kind} plugin by name"})
        schema["properties"][stage] = {
            "description": f"the {kind} stage: a plugin and its options",
            "default": {"plugin": default},
            "anyOf": branches,
        }
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "covplan mission"
    return schema
