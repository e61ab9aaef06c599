"""Where the time of one ``reflectfit estimate`` goes: its stages and Dr.Jit's kernel compilation.

    python benchmarks/profile_estimate.py [--cprofile FILE] [--kernels FILE.pkl] -- ESTIMATE ARGUMENTS...

Runs ``reflectfit estimate`` with the given arguments in this process, with Dr.Jit's kernel history on, and prints
per stage (the pipeline functions listed in ``STAGES``, nested) its calls and wall seconds (inclusive), and the
Dr.Jit kernels launched while it was the innermost stage (exclusive): how many, how many were compiled (in no
cache), loaded from the on-disk cache (``~/.drjit``) or found in the process's memory, and the seconds of code
generation, compilation and execution. A first run with an empty on-disk cache (``HOME`` pointing at an empty
folder) measures the compilation; a second in a fresh process measures what is left when the disk cache holds
the kernels. ``--kernels`` pickles the compiled kernels (stage, hash, operation count, compile ms,
IR) to find what makes two runs' kernels differ. Diagnosis only (benchmarks/RESULTS_textures.md, "The painted vase's command in 60 s").
"""

import functools
import importlib
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

#: (module, attribute path) of the functions timed as stages.
STAGES = [
    ("reflectfit.pipeline.estimate", "load_inputs"),
    ("reflectfit.pipeline.estimate", "estimate"),
    ("reflectfit.pipeline.texture", "estimate_texture"),
    ("reflectfit.pipeline.texture", "_estimate_texture"),
    ("reflectfit.pipeline.indirect", "indirect_images"),
    ("reflectfit.pipeline.texture", "apply_texture_refinement"),
    ("reflectfit.pipeline.texture_refine", "_Target.__init__"),
    ("reflectfit.pipeline.texture_refine", "_Target.prepare"),
    ("reflectfit.pipeline.texture_refine", "_curvature_step"),
    ("reflectfit.pipeline.texture_refine", "_Target.render"),
    ("reflectfit.pipeline.texture_edges", "apply_edge_reconstruction"),
    ("reflectfit.pipeline.texture_report", "write_texture_outputs"),
    ("reflectfit.pipeline.report", "write_outputs"),
]


class Profile:
    def __init__(self):
        import drjit as dr

        self.dr = dr
        self.stack = ["(outside the stages)"]
        self.stats = {}
        self.compiled = []                  # (stage, hash, operation count, compile ms, IR) of compiled kernels

    def row(self, name):
        return self.stats.setdefault(name, {"calls": 0, "wall": 0.0, "kernels": 0, "compiled": 0, "disk": 0,
                                            "memory": 0, "codegen": 0.0, "backend": 0.0, "execution": 0.0})

    def drain(self):
        s = self.row(self.stack[-1])
        for k in self.dr.kernel_history():
            s["execution"] += k.get("execution_time", 0.0) / 1000
            if k.get("type") != self.dr.KernelType.JIT:
                continue
            s["kernels"] += 1
            s["codegen"] += k.get("codegen_time", 0.0) / 1000
            s["backend"] += k.get("backend_time", 0.0) / 1000
            if k.get("cache_hit"):
                s["memory"] += 1
            elif k.get("cache_disk"):
                s["disk"] += 1
            else:
                s["compiled"] += 1
                self.compiled.append((self.stack[-1], k.get("hash"), k.get("operation_count"),
                                      k.get("backend_time", 0.0), k.get("ir")))

    def wrap(self, name, fn):
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            self.drain()
            self.stack.append(name)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.drain()
                self.stack.pop()
                r = self.row(name)
                r["calls"] += 1
                r["wall"] += time.perf_counter() - t0
        return timed

    def table(self, total):
        lines = [f"total wall {total:.1f} s",
                 "| stage | calls | wall s (incl.) | kernels | compiled | from disk | in memory | codegen s | "
                 "compile s | execution s |", "|---|---|---|---|---|---|---|---|---|---|"]
        for name, r in self.stats.items():
            lines.append(f"| {name} | {r['calls']} | {r['wall']:.1f} | {r['kernels']} | {r['compiled']} | {r['disk']} "
                         f"| {r['memory']} | {r['codegen']:.1f} | {r['backend']:.1f} | {r['execution']:.1f} |")
        tot = {k: sum(r[k] for r in self.stats.values()) for k in ("kernels", "compiled", "disk", "memory",
                                                                   "codegen", "backend", "execution")}
        lines.append(f"| all | | {total:.1f} | {tot['kernels']} | {tot['compiled']} | {tot['disk']} | {tot['memory']} "
                     f"| {tot['codegen']:.1f} | {tot['backend']:.1f} | {tot['execution']:.1f} |")
        return "\n".join(lines)


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    prof_file = kernels_file = None
    if argv[:1] == ["--cprofile"]:
        prof_file, argv = argv[1], argv[2:]
    if argv[:1] == ["--kernels"]:
        kernels_file, argv = argv[1], argv[2:]
    if argv[:1] == ["--"]:
        argv = argv[1:]
    t0 = time.perf_counter()
    from reflectfit import _variant  # noqa: F401  (sets the Mitsuba variant)
    from reflectfit.cli import main as cli_main

    import drjit as dr

    prof = Profile()
    for mod_name, attr in STAGES:
        mod = importlib.import_module(mod_name)
        owner, parts = mod, attr.split(".")
        for p in parts[:-1]:
            owner = getattr(owner, p)
        setattr(owner, parts[-1], prof.wrap(attr, getattr(owner, parts[-1])))
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    if prof_file:
        import cProfile

        pr = cProfile.Profile()
        pr.enable()
    try:
        rc = cli_main(["estimate", *argv])
    finally:
        if prof_file:
            pr.disable()
            pr.dump_stats(prof_file)
        prof.drain()
        print(prof.table(time.perf_counter() - t0), flush=True)
        if kernels_file:
            import pickle

            with open(kernels_file, "wb") as fh:
                pickle.dump(prof.compiled, fh)
    return rc


if __name__ == "__main__":
    sys.exit(main())
