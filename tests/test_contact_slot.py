"""The contact-law slot (issue 29 item 2): a law is one module and one registry entry,
``[piston] contact`` picks it, and everything downstream follows from the config.

A toy law is defined here, in one place (its registry entry below and its Warp
functions in ``build``: this module is its kernel module): a linear spring-dashpot at
each skirt end, W = max(0, k_lin delta + c_lin delta_dot) for delta = |e| - c > 0. It is
registered for this module's tests only; they show that it is picked by the config,
reaches a sweep's Parquet table (the metadata records it, the numbers are not Hertz's),
and that the maps and ``pistonnes best`` run on it; and that the default law keeps the
config hash it had before the key existed."""

# no `from __future__ import annotations`: Warp reads the structs' annotations as objects
import dataclasses
import pickle

import numpy as np
import pytest
import warp as wp

import pistonnes
from pistonnes.cli.main import main
from pistonnes.config import Config, config_from_dict, with_later_keys
from pistonnes.errors import ConfigError
from pistonnes.io.manifest import config_differences
from pistonnes.kernels import eom, models
from pistonnes.kernels.cache import built_once
from pistonnes.kernels.plugins import AbsorberFunctions, AbsorberKernel, ContactFunctions, ContactLawKernel
from pistonnes.model.contacts import ContactLaw, register_contact_law, unregister_contact_law
from pistonnes.model.layout import PISTON_GEOMETRY, Model
from pistonnes.model.parameters import Parameter, nonnegative, positive
from pistonnes.sweep.scan import sweep_hash

LINEAR = ContactLaw(
    name="linear_spring",
    doc="a linear spring-dashpot at each skirt end, W = max(0, k_lin delta + c_lin delta_dot) (a test's toy)",
    params=(
        Parameter("k_lin", "N/m", 2.2e8, "linear contact stiffness", (positive,)),
        Parameter("c_lin", "N s/m", 170.0, "linear contact damping", (nonnegative,)),
    ),
    kernel=__name__,  # this module: build below
)


@built_once
def build(real, columns: tuple) -> ContactFunctions:
    """The toy law's Warp functions (kernels/plugins.py, ContactLawKernel)."""
    zero = real(0.0)
    one = real(1.0)
    col_k, col_c = columns

    @wp.struct
    class Constants:
        k_lin: real  # [N/m]
        c_lin: real  # [N s/m]

    @wp.func
    def constants(params: wp.array2d(dtype=real), i: int, m_eq: real) -> Constants:
        c = Constants()
        c.k_lin = params[i, wp.static(col_k)]
        c.c_lin = params[i, wp.static(col_c)]
        return c

    @wp.func
    def load(e: real, e_d: real, clearance: real, c: Constants):
        delta = wp.abs(e) - clearance
        W = zero
        F = zero
        delta_d = zero
        if delta > zero:
            side = one
            if e < zero:
                side = -one
            delta_d = side * e_d
            W = wp.max(c.k_lin * delta + c.c_lin * delta_d, zero)
            F = -side * W
        return W, F, delta_d

    return ContactFunctions(Constants=Constants, constants=constants, load=load)


@pytest.fixture(scope="module", autouse=True)
def linear_law():
    register_contact_law(LINEAR)
    yield LINEAR
    unregister_contact_law(LINEAR.name)


# a fixed warm-up, few cycles and two starts a design: the path, not the physics' settling
FEW = "[solver]\nwarmup_cycles = 1\nmax_warmup_cycles = 1\neval_cycles = 2\nreplicates = 2\n"
SWEEP = "[sweep]\nspeed_rpm = [3500.0]\nk_t = [20.0, 110.0]\nc_t = [0.0, 0.02]\n"
LINEAR_PISTON = '[piston]\ncontact = "linear_spring"\nk_lin = 2.0e8\n'

# the default config's hashes before [piston] contact existed (main at 6c4b92c)
DEFAULT_HASH, DEFAULT_SWEEP_HASH = "745e85cf44087871", "5b8a639ed128b79a"


def test_the_law_is_picked_by_piston_contact_and_its_keys_are_the_law_s():
    """[piston] contact names the law; the section's keys are then the law's (with its
    defaults), the model and the design row carry it, the resolved config and the hash
    record it, and a Hertz key under it says whose key it is."""
    cfg = pistonnes.load_config(LINEAR_PISTON)
    assert cfg.piston.contact == "linear_spring" and (cfg.piston.k_lin, cfg.piston.c_lin) == (2.0e8, 170.0)
    assert not hasattr(cfg.piston, "k_H")
    assert cfg.model == Model(absorbers=1, contact="linear_spring") and cfg.model.name == "3dof_linear_spring"
    assert cfg.model.baseline == Model(absorbers=0, contact="linear_spring")
    assert cfg.row_model.params[: len(PISTON_GEOMETRY) + 2] == (*PISTON_GEOMETRY, "k_lin", "c_lin")
    piston = cfg.to_dict()["piston"]
    assert piston["contact"] == "linear_spring" and piston["k_lin"] == 2.0e8 and "k_H" not in piston
    assert config_from_dict(cfg.to_dict()) == cfg and cfg.hash() != Config().hash()
    assert pickle.loads(pickle.dumps(cfg)) == cfg  # a law's section class is made at run time
    swapped = Config().replace(**{"piston.contact": "linear_spring", "piston.clearance": 2e-5})
    assert swapped.piston == cfg.piston.__class__(**{**vars(cfg.piston), "clearance": 2e-5, "k_lin": 2.2e8})
    with pytest.raises(ConfigError) as bad:
        pistonnes.load_config(LINEAR_PISTON + "k_H = 7.0e10\n")
    message = str(bad.value)
    assert message.startswith("<config text>:4: [piston] k_H = 70000000000.0: a parameter of contact law 'hertz', ")
    assert message.endswith(
        "not of contact = 'linear_spring'; expected one of m_pis, m_pin, I_pis, a, b, L, C_p, C_g, clearance, contact, k_lin, c_lin"
    )
    assert bad.value.key == "piston.k_H"


def test_an_unknown_law_is_one_line_naming_the_key_the_value_and_the_registered_laws():
    for piston in ({"contact": "oil"}, {"contact": "oil", "k_H": 7.0e10}):
        with pytest.raises(ConfigError) as bad:
            config_from_dict({"piston": piston})
        message = str(bad.value)
        assert message == "[piston] contact = 'oil': expected a registered contact law, one of 'hertz', 'linear_spring'"
        assert bad.value.key == "piston.contact"
    with pytest.raises(ConfigError) as bad:
        pistonnes.load_config('[solver]\neval_cycles = 2\n[piston]\ncontact = "oil"\n')
    assert (
        str(bad.value)
        == "<config text>:4: [piston] contact = 'oil': expected a registered contact law, one of 'hertz', 'linear_spring'"
    )
    with pytest.raises(ConfigError, match=r"^\[piston\] contact = 'oil': expected a registered contact law"):
        Config().replace(**{"piston.contact": "oil"})


def test_the_entries_name_modules_that_offer_their_protocols():
    """The registry entries name kernel modules that kernels/models.py checks against
    their protocols (kernels/plugins.py); a law's builder is given its parameters'
    columns, then those of the parameters it reads besides."""
    model = Model(absorbers=1)
    assert isinstance(models.contact_law(model), ContactLawKernel)
    assert isinstance(models.absorber_type(model), AbsorberKernel)
    equations = eom.build(wp.float64, Model(absorbers=1, contact="linear_spring"))
    assert isinstance(equations.contact, ContactFunctions) and isinstance(equations.absorber, AbsorberFunctions)
    reading = register_contact_law(dataclasses.replace(LINEAR, name="linear_reading", reads=("L", "bore")))
    broken = register_contact_law(ContactLaw(name="no_kernel", doc="a module without build", params=(), kernel="math"))
    try:
        two = Model(absorbers=2, contact=reading.name)
        assert models.contact_columns(two) == (9, 10, 5, 16) == tuple(two.P[n] for n in ("k_lin", "c_lin", "L", "bore"))
        with pytest.raises(TypeError, match="contact law 'no_kernel': module math lacks build"):
            models.contact_law(Model(contact=broken.name))
        with pytest.raises(ValueError, match="'linear_spring' is registered already"):
            register_contact_law(LINEAR)
    finally:
        unregister_contact_law(reading.name)
        unregister_contact_law(broken.name)


def test_the_default_law_keeps_the_hash_of_before_the_key_and_old_manifests_resume():
    """``[piston] contact = "hertz"`` (the default) is left out of the hash, so the
    default config hashes as before the key existed; a manifest written before it reads
    as holding the default, so its sweep resumes. The dataset's metadata still holds it."""
    cfg = Config()
    assert (cfg.hash(), sweep_hash(cfg)) == (DEFAULT_HASH, DEFAULT_SWEEP_HASH)
    assert pistonnes.load_config('[piston]\ncontact = "hertz"\n').hash() == DEFAULT_HASH
    assert cfg.to_dict()["piston"]["contact"] == "hertz"
    before = cfg.to_dict()
    del before["piston"]["contact"]
    assert config_differences(with_later_keys(before), with_later_keys(cfg.to_dict())) == []
    linear = pistonnes.load_config(LINEAR_PISTON).to_dict()
    assert ("[piston] contact", '"hertz"', '"linear_spring"') in config_differences(with_later_keys(before), linear)


def test_a_sweep_of_the_law_reaches_the_table_the_maps_and_best(tmp_path, capsys):
    """From the command line: a sweep of the toy law writes its Parquet table (the
    metadata's config records the law and its parameters, with their units where
    swept), the maps are drawn from it and ``pistonnes best`` answers on it, integrating
    its picks again with the law; the numbers differ from the Hertz sweep's."""
    path = tmp_path / "linear.toml"
    path.write_text(LINEAR_PISTON + FEW + SWEEP + "k_lin = [1.5e8, 3.0e8]\n")
    out = tmp_path / "linear"
    assert main(["sweep", str(path), "--out", str(out), "--device", "cpu"]) == 0
    df = pistonnes.read_sweep(out)
    assert len(df) == 8 and (df["status"] == "ok").all() and df["dV_severity_top"].notna().all()
    meta, piston = df.attrs["metadata"], df.attrs["config"]["piston"]
    assert piston["contact"] == "linear_spring" and piston["c_lin"] == 170.0 and "k_H" not in piston
    assert meta["model"] == "3dof_linear_spring" and df.attrs["units"]["k_lin"] == "N/m"
    assert sweep_hash(pistonnes.load_config(df.attrs["config"])) == meta["config_hash"]
    assert sorted(set(df["k_lin"])) == [1.5e8, 3.0e8]
    stiff, soft = (df[df["k_lin"] == k].reset_index(drop=True) for k in (3.0e8, 1.5e8))
    assert not np.array_equal(stiff["base_severity_top"], soft["base_severity_top"])
    assert list((out / "plots").glob("*.png")), "the maps are drawn from the law's table"
    capsys.readouterr()
    assert main(["best", str(out)]) == 0
    text = capsys.readouterr().out
    assert "best designs for severity at the skirt top" in text and "re-evaluated on fresh starts" in text

    hertz = tmp_path / "hertz"
    pistonnes.run_sweep(pistonnes.load_config(FEW + SWEEP), hertz, device="cpu")
    other = pistonnes.read_sweep(hertz)
    assert other.attrs["config"]["piston"]["contact"] == "hertz" and other.attrs["metadata"]["model"] == "3dof"
    mine = df[df["k_lin"] == 1.5e8].reset_index(drop=True)
    assert list(zip(mine["k_t"], mine["c_t"], strict=True)) == list(zip(other["k_t"], other["c_t"], strict=True))
    assert not np.allclose(mine["severity_top"], other["severity_top"])
    assert not np.allclose(mine["base_energy"], other["base_energy"])
