"""Shot files: the YAML format of a shot, its validation, and the library of shots.

`load("dolly")` reads the library shot ``cinema_env/shotfile/library/dolly.yaml`` (package
data, so that `cinema_env.parallel_env("dolly")` resolves a name with nothing above this
package installed); `load(path)` reads any file; `loads(text)` parses a string;
`from_document(data)` validates parsed shot data; `names()` lists the library. Anything wrong
raises one `ScenarioError` naming every bad field by its path in the file. The modules:
`loader` (reading, error paths), `cross_checks` (the checks across the file), `schema` and
`schema_bodies` (the per-value checks, pydantic, on `fields`' bounded types), `yaml_reader` (a
bounded YAML 1.2 reader), `limits` (size and range limits). The format is
documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

from cinema_env.shotfile.loader import ScenarioError, from_document, load, loads, names

__all__ = ["ScenarioError", "from_document", "load", "loads", "names"]
