"""tools/perf_kernels.py: the generated C++ line -> Python line and function map it attributes samples with (the
``perf`` run itself needs Linux perf and is not part of the suite)."""

import importlib.util
from pathlib import Path

spec = importlib.util.spec_from_file_location("perf_kernels", Path(__file__).parents[1] / "tools" / "perf_kernels.py")
tool = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tool)

GENERATED = """\
static void pair_point_0(
    wp::float32 var_r)
{
    // overlap = r + rj - dist                                                    <L 62>
    var_1 = wp::add(var_r, var_rj);
    var_2 = wp::sub(var_1, var_dist);
    // n = d * (1.0 / dist)                                                        <L 63>
    var_3 = wp::div(var_4, var_dist);
}
void body_forces_cpu_kernel_forward(
    int task_index)
{
    // b = wp.tid()                                                                <L 302>
    var_0 = builtin_tid1d();
}
"""


def test_each_generated_line_maps_to_the_python_line_above_it_and_its_function(tmp_path):
    cpp = tmp_path / "k.cpp"
    cpp.write_text(GENERATED)
    label, func = tool.source_lines(cpp)
    assert (func[5], label[5]) == ("pair_point_0", 62)  # var_1 = ...
    assert (func[6], label[6]) == ("pair_point_0", 62)
    assert (func[8], label[8]) == ("pair_point_0", 63)
    assert func[2] == "pair_point_0" and label[2] is None  # the signature: no Python line yet
    assert (func[14], label[14]) == ("body_forces_cpu_kernel_forward", 302)
