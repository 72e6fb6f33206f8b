"""dcbf collect --family F --objects-from DIR: the family's layout and push height, the library's objects."""

from __future__ import annotations

from dcbf_zoo.cli import main
from dcbf_zoo.data import open_dataset

CAN = """<mujoco><worldbody><body>
  <geom type="cylinder" size="0.033 0.06" mass="0.35"/>
</body></worldbody></mujoco>"""


def test_a_shelf_of_your_own_objects(tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "can.xml").write_text(CAN)
    out = tmp_path / "shelf-of-cans"
    code = main(["collect", "--out", str(out), "--family", "shelf", "--objects-from", str(tmp_path / "models"),
                 "--objects", "3", "--area", "0.4", "0.4", "--episodes", "1", "--quiet"])
    assert code == 0
    config = open_dataset(out).parts[0].scene_config
    assert config.layout == "rows" and config.ee_height == 0.09 and config.kinds == () and config.object_names == ("can",)
