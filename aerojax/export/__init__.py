"""Export a trained compensator to one portable file for aerojax.deploy (NumPy, no JAX);
`python -m aerojax.export --checkpoint DIR [--run I] --out FILE`.

The file holds everything the control law (4) with d_hat = mu_theta(s) (14) needs: the actor's
layers, its shape, activation and bound, the nominal model and lambda of the training
configuration, the reference, the control period, the voltage limit (the training's `v_max`, or
its --plant preset's, unless overridden), the units, and the simulated plant it was trained on
(`trained_on`: the preset's name, or the plant file's path, and the parameters, as the run recorded
them; the plant `deploy --sim` simulates; `plant_file`: a plant file's recorded content, its path,
source and uncertainty, null for a preset) and, for a
compensator with memory (aerojax.memory), `memory`: its base and integrator, the integral as the
network's fifth input (null otherwise); `meta.version` is aerojax.deploy.FORMAT_VERSION. Written
atomically (temporary file, then rename).
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from aerojax import __version__, atomic, configio, deploy, env, evaluate, memory, networks, reference, rundir, run

UNITS = {"alpha": "rad", "alpha_dot": "rad/s", "t": "s", "voltage": "V", "d_hat": "rad/s^2",
         "I_p": "kg m^2", "M_b": "kg", "D_m": "m", "K_v": "N/V", "D_t": "m", "g": "m/s^2", "lam": "1/s",
         "control_dt": "s", "v_max": "V", "reference.amplitude": "rad", "reference.omega": "rad/s"}


def document(cfg: run.TrainConfig, actor_params, source: dict, v_max: float | None = None) -> tuple[dict, dict]:
    """(meta, arrays) of the policy file for actor parameters of one run trained with `cfg`;
    `source` says where they came from; v_max overrides cfg.v_max."""
    arrays = {}
    for i, layer in enumerate(networks.layers(actor_params)):
        arrays[f"layer{i}/kernel"] = np.asarray(layer["kernel"], np.float32)
        arrays[f"layer{i}/bias"] = np.asarray(layer["bias"], np.float32)
    params = env.build(cfg)  # the run's own environment (cfg: run.config_of of the run)
    nom, sim = params.controller.nominal, params.plant
    ref = reference.Reference()
    mem = memory.of(cfg)
    network = {"hidden": list(cfg.net.hidden), "activation": "tanh", "mean_bound": cfg.net.mean_bound,
               "mean_slope": cfg.net.mean_slope, "obs_scale": list(cfg.net.obs_scale),
               "inputs": ["alpha", "alpha_dot", "alpha_d", "alpha_d_dot"]}
    if mem is not None and mem.integral_input:
        network.update(inputs=[*network["inputs"], "integral_eta"], integral_scale=mem.integral_scale)
    meta = {
        "format": deploy.FORMAT, "version": deploy.FORMAT_VERSION, "aerojax": __version__,
        "network": network, "memory": None if mem is None else memory_document(mem),
        "nominal": {k: float(getattr(nom, k)) for k in ("I_p", "M_b", "D_m", "K_v", "D_t", "g")},
        "lam": float(params.controller.lam), "control_dt": params.timing.control_dt,
        "reference": {"amplitude": float(ref.amplitude), "omega": float(ref.omega)},
        "v_max": params.v_max if v_max is None else v_max, "units": UNITS, "source": source,
        "trained_on": {"preset": cfg.plant, **{k: float(getattr(sim, k)) for k in ("I_p", "M_b", "D_m", "K_v", "D_t", "g")}},
        "plant_file": None if cfg.plant_file is None else configio.jsonable(cfg.plant_file),
    }
    return meta, arrays


def memory_document(mem: memory.Memory) -> dict:
    """The meta document's "memory": the base, the integral input and the integrator (k_p 1/s,
    k_i 1/s^2, lam 1/s, dt s, v_max V or null) that aerojax.deploy carries."""
    pi = mem.integrator
    v_max = float(pi.v_max)
    return {"base": mem.base, "integral_input": mem.integral_input, "k_p": float(pi.k_p), "k_i": float(pi.k_i),
            "lam": float(pi.lam), "dt": float(pi.dt), "v_max": v_max if v_max != float("inf") else None}


def write(path, meta: dict, arrays: dict) -> pathlib.Path:
    """Write the policy file atomically; returns its path."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.save_npz(path, meta=np.array(json.dumps(meta)), **arrays)
    return path



def from_checkpoint(train_dir, path, index: int | None = None, v_max: float | None = None) -> tuple[pathlib.Path, dict]:
    """Export run `index` (default: evaluate.best_run) of a training output directory to the policy
    file `path`, in the environment the run was trained in (its own lambda, plant, limit and
    timing, run.config_of); returns (path, meta). ValueError or checkpoint.CheckpointError when
    the directory cannot be read."""
    policy = evaluate.checkpoint_policy(train_dir, index)
    actor = policy.params[0] if memory.enabled(policy.config) else policy.params  # with memory: (actor, Memory)
    info, runs = policy.info, rundir.read_description(pathlib.Path(train_dir))[1]
    source = {"checkpoint": str(train_dir), **{k: info[k] for k in ("index", "algo", "lr", "seed", "episodes",
                                                                    "final_mean_return") if k in info},
              **runs[info["index"]].setting}  # a --grid's values
    meta, arrays = document(policy.config, actor, source, v_max)
    return write(path, meta, arrays), meta
