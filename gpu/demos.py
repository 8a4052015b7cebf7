"""The seed's demos A to H: Phong against Gouraud on the dodecahedron.

Ka 0.2, Ks 0.5, Kd 0.5 throughout (the seed's "Results"); demos A to E move
n from 800 down to 1 with the light at (0, 0, 2), F to H keep n = 100 and
move the light.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cpu_ref import pipeline
from cpu_ref.errors import InputError
from cpu_ref.output import write_image
from cpu_ref.scene import Image, Lights, Material, PointLight, Scene, Shading

SHADINGS = ("phong", "gouraud")


@dataclass(frozen=True)
class Demo:
    label: str
    light: tuple[float, float, float]
    n: float

    def scene(self, shading: str, size: tuple[int, int]) -> Scene:
        return Scene(
            image=Image(*size),
            material=Material(ka=0.2, kd=0.5, ks=0.5, n=self.n),
            lights=Lights(points=(PointLight(position=self.light, ip=1.0),)),
            shading=Shading(model=shading),
            source=f"demo {self.label}",
        )


DEMOS = (
    Demo("A", (0.0, 0.0, 2.0), 800.0),
    Demo("B", (0.0, 0.0, 2.0), 100.0),
    Demo("C", (0.0, 0.0, 2.0), 25.0),
    Demo("D", (0.0, 0.0, 2.0), 10.0),
    Demo("E", (0.0, 0.0, 2.0), 1.0),
    Demo("F", (2.0, 2.0, 2.0), 100.0),
    Demo("G", (20.0, 0.0, 20.0), 100.0),
    Demo("H", (2.0, 0.0, 2.0), 100.0),
)


def write_demos(out_dir: Path, backend: str, size: tuple[int, int], gl: str | None = None) -> list[Path]:
    """Render every demo with both shadings on the chosen backends, as EXR and PNG.

    Files are named ``{label}_{shading}_{backend}.{exr,png}``; returns their paths.
    """
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out_dir}: cannot create output folder: {exc.strerror}") from None
    backends = ("cpu", "gpu") if backend == "both" else (backend,)
    ctx = None
    if "gpu" in backends:
        from gpu import context

        ctx = context.get_context(gl)
    written = []
    for demo in DEMOS:
        for shading in SHADINGS:
            prepared = pipeline.prepare(demo.scene(shading, size))
            for b in backends:
                if b == "cpu":
                    frame = pipeline.render(prepared)
                else:
                    from gpu import render

                    frame = render.render(prepared, ctx)
                for ext in ("exr", "png"):
                    written.append(write_image(frame, out_dir / f"{demo.label}_{shading}_{b}.{ext}"))
    return written
