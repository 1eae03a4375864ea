"""FMI plumbing shared by the project's pythonfmu entry scripts (no physics).

``ModelSlave`` keeps the FMU's variables in plain lists (pythonfmu getters/setters index them),
escapes '%' in log messages (the C wrapper uses them as printf formats), saves and restores the
whole model state (pythonfmu saves only registered variables by default, so the model's own
numpy state and the lists named in ``STATE`` are added, and the state is pickled for bytes), and
keeps the host alive when a call raises (see ``_guarded``), and releases pythonfmu's interpreter
state before the host's exit handlers run (see ``release_pythonfmu_state_at_exit``).
The module name is unique on purpose: every Python FMU in a process shares one interpreter.
"""
import atexit
import ctypes
import functools
import os
import pickle
import sys

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial
from pythonfmu.enums import Fmi2Status


def join_package(script: str) -> None:
    """Make this FMU's copy of the curvedrail package serve the modules that the FMUs already
    loaded in this process lack. Every pythonfmu FMU in a host shares one interpreter, so the
    first FMU's ``curvedrail`` is the one imported; and each FMU ships only the modules it needs
    (railcosim.fmus.build.shipped_modules). This FMU's package folder is registered in
    ``curvedrail._copies.COPIES`` and added to the ``__path__`` of every package already loaded
    (a package loaded later adds it itself). Call it first in an entry script."""
    import importlib
    from pathlib import Path

    if "curvedrail" not in sys.modules:            # the first FMU: its copy is the one imported
        return
    root = Path(script).resolve().parent / "curvedrail"
    if not root.is_dir():
        return
    copies = importlib.import_module("curvedrail._copies").COPIES
    if str(root) not in copies:
        copies.append(str(root))
    for name, module in list(sys.modules.items()):
        if (name == "curvedrail" or name.startswith("curvedrail.")) and isinstance(getattr(module, "__path__", None), list):
            folder = str(root.joinpath(*name.split(".")[1:]))
            if folder not in module.__path__ and os.path.isdir(folder):
                module.__path__.append(folder)


def car_acceleration_rows(k: int, store: list, base: int) -> list:
    """The vehicle FMUs' outputs of car k (1-based): carbody bounce and pitch, each bogie's bounce
    and pitch accelerations, at store[base .. base + 5], as rows of ModelSlave.register_outputs."""
    c = f"car[{k}]"
    rows = [(f"{c}.a_carbody", "Carbody bounce acceleration, positive down", store, base),
            (f"{c}.a_pitch", "Carbody pitch acceleration, positive nose down", store, base + 1)]
    for j in range(2):
        rows += [(f"{c}.bogie[{j + 1}].a", f"Bogie {j + 1} bounce acceleration, positive down", store, base + 2 + 2 * j),
                 (f"{c}.bogie[{j + 1}].a_pitch", f"Bogie {j + 1} pitch acceleration, positive nose down", store,
                  base + 3 + 2 * j)]
    return rows


def escape(msg) -> str:
    """The C wrapper uses the message as a printf format: escape '%'."""
    return str(msg).replace("%", "%%")


#: Methods of the slave that pythonfmu's C wrapper calls on the instance.
ENTRY_POINTS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
                "terminate", "get_real", "get_integer", "get_boolean", "get_string", "set_real",
                "set_integer", "set_boolean", "set_string", "_get_fmu_state", "_set_fmu_state")


def _hold(*objects):
    for obj in objects:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _guarded(method):
    """Re-raise what ``method`` raises (pythonfmu reports it as fmi2Fatal with the exception in the
    log), after taking one extra reference to the objects the C wrapper will release twice.

    pythonfmu 0.7.0 (PySlaveInstance::handle_py_exception) releases its references to the slave
    class, the instance and the log queue when a call raises, without forgetting them, and
    releases them again in fmi2FreeInstance. Each exception thus took one reference too many from
    objects that live on: after a few failed calls in one process the class (shared by all
    instances) was freed while in use, and the host crashed later at random (segmentation fault
    in garbage collection or at exit). The extra references balance that; should a later pythonfmu
    release only once, they merely keep three small objects alive."""
    @functools.wraps(method)
    def call(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except BaseException:
            _hold(type(self), self, self.log_queue)
            raise
    call.guarded = True
    return call


#: Libraries whose pythonfmu state is released at exit (real paths), with their handles.
_RELEASE_AT_EXIT: dict = {}


def _loaded_libraries() -> set:
    """Real paths of the shared objects mapped into this process (Linux: /proc/self/maps)."""
    paths = set()
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                parts = line.split(None, 5)
                if len(parts) == 6 and parts[5].rstrip().endswith(".so"):
                    paths.add(parts[5].rstrip())
    except OSError:
        pass
    return paths


def release_pythonfmu_state_at_exit(resources) -> list:
    """Have this FMU's pythonfmu binary release its interpreter state from a Python atexit handler,
    before the C library's exit handlers run. Returns the binaries registered (real paths).

    pythonfmu 0.7.0's binary keeps that state in a static ``std::shared_ptr<PyState>`` and resets
    it again in a function marked ``__attribute__((destructor))`` (``finalizePythonInterpreter``).
    When a process exits with the library still loaded (a host that never unloads it, or one
    whose dlclose does not unmap it), glibc runs the C++ static destructors (``__cxa_atexit``)
    before the libraries' destructor functions (``_dl_fini``): the shared_ptr is destroyed and its
    control block freed first, and ``finalizePythonInterpreter`` then decrements a counter inside
    that freed block (and calls through its vtable if the counter happened to read 1). That is a
    4-byte write into a freed 128-byte heap chunk: harmless while the chunk sits in glibc's thread
    cache (the write hits its key), heap corruption when it sits in the unsorted bin (the write
    hits its ``bk`` pointer: "corrupted double-linked list" in a later free, found by scipy's
    libgfortran exit handler). Which of the two depends on the heap's history, hence the aborts
    in some runs only, and their link to numba (LLVM's many C++ frees at exit) and Python's hash
    seed. valgrind: "Invalid read of size 4 ... in finalizePythonInterpreter ... 8 bytes inside a
    block of size 128 free'd ... by __run_exit_handlers ... alloc'd by pythonfmu::createInstance".

    Calling the exported ``finalizePythonInterpreter`` while the state is still alive releases it
    properly (in a Python host its thread has already finished: nothing else happens) and leaves
    the shared_ptr empty, so both later releases do nothing. The dlopen handle taken here also
    keeps the library loaded until then. Only Linux binaries have the defect in this form
    (pythonfmu ships linux64 and win64; on Windows DllMain runs before the static destructors).
    """
    if not sys.platform.startswith("linux") or not resources:
        return []
    from pathlib import Path
    binaries = Path(resources).parent / "binaries" / "linux64"
    try:
        ours = {os.path.realpath(p) for p in binaries.glob("*.so")}
    except OSError:
        return []
    done = []
    for path in ours & _loaded_libraries():
        if path in _RELEASE_AT_EXIT:
            done.append(path)
            continue
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)   # the loaded copy, or an error
            release = lib.finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        release.restype, release.argtypes = None, []
        _RELEASE_AT_EXIT[path] = lib
        atexit.register(release)
        done.append(path)
    return done


def _strip_if_redefined_by_find_class(cls) -> bool:
    """True (and ``cls`` emptied) if ``cls`` is the throw-away copy that pythonfmu 0.7.0's
    ``findClass`` makes at each instantiation.

    ``findClass`` imports the entry script as a module and then compiles and executes the
    script's source again, with the module's dict as globals and a fresh dict as locals, to find
    the slave class by name; it then takes the class from the module and discards the copy. The
    copy leaked: the list of its MRO made by findClass is never released, so the class, its
    functions and the freshly compiled code objects of the whole script stayed alive (measured:
    75 kB per instantiation of the rail FMU, 61 kB of the vehicle FMU; 1000 cycles +75 MB). And
    findClass releases the module dict once (``Py_DECREF`` of the borrowed ``PyModule_GetDict``),
    which only the leaked functions' references to their globals kept from freeing the dict.
    So here, for a class defined at the top level of code run with separate locals (only that
    re-execution does so; an import or a reload runs with locals = globals): take the one
    reference to the module dict that findClass will release, and delete the copy's own
    attributes (what is left, a bare class object, is about 1 kB), and unbind the script's
    imported classes from those locals."""
    if os.environ.get("CURVEDRAIL_FINDCLASS_FIX", "1") == "0":     # 0: pythonfmu as shipped (tests)
        return False
    frame = sys._getframe(1)
    for _ in range(3):               # the class statement's scope, above ABCMeta.__new__
        if frame is None or frame.f_code.co_name == "<module>":
            break
        frame = frame.f_back
    if frame is None or frame.f_code.co_name != "<module>":
        return False
    if frame.f_locals is frame.f_globals:
        return False
    module = sys.modules.get(cls.__module__)
    if module is None or vars(module) is not frame.f_globals:
        return False
    original = frame.f_globals.get(cls.__name__)
    if original is None or original is cls or not isinstance(original, type):
        return False
    _hold(frame.f_globals)
    # findClass leaks the repr of every class in the MRO of every class bound in these locals
    # (the script's imported classes too): leave only the copy, bound after this returns.
    # Names looked up later in the script fall back to the globals, which hold the same objects.
    for name, value in list(frame.f_locals.items()):
        if isinstance(value, type):
            del frame.f_locals[name]
    for name in list(vars(cls)):
        if name not in ("__module__", "__qualname__", "__doc__", "__dict__", "__weakref__"):
            try:
                delattr(cls, name)
            except (AttributeError, TypeError):
                pass
    return True


class ModelSlave(Fmi2Slave):
    """Base of the project's slaves: subclasses set ``self.model`` (with get_state/set_state)
    and list ``STATE``: names of list attributes (copied) and scalars saved with the state."""

    STATE: tuple = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if _strip_if_redefined_by_find_class(cls):
            return
        for name in ENTRY_POINTS:
            method = getattr(cls, name)
            if not getattr(method, "guarded", False):
                setattr(cls, name, _guarded(method))

    # A master exchanges the same lists of value references every step. For a list whose
    # variables all live in plain lists (getters from _get/_get_before, setters from _set), a plan
    # of runs (list, start, stop) of consecutive elements is made once; a call is then a few list
    # slices, not one Python getter call per value.
    _MAX_PLANS = 64

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._get_plans, self._set_plans = {}, {}
        if os.environ.get("CURVEDRAIL_PYTHONFMU_EXIT_FIX", "1") != "0":   # 0: pythonfmu's exit as shipped (tests)
            release_pythonfmu_state_at_exit(self.resources)
        if self.resources and sys.path.count(self.resources) > 1:
            # pythonfmu inserts the resources folder at the front of sys.path at every
            # instantiation: keep one (1000 instances made sys.path 1000 entries long, and every
            # import that misses looked through all of them)
            first = sys.path.index(self.resources)
            sys.path[first + 1:] = [p for p in sys.path[first + 1:] if p != self.resources]

    def get_real(self, vrs):
        """pythonfmu's get_real without its per-variable type checks (getters looked up once)."""
        key = tuple(vrs)
        plan = self._get_plans.get(key)
        if plan is None:
            plan = self._plan(key, self._real_getter, "source")
        if plan:
            hooks, runs = plan
            for hook in hooks:
                hook()
            if len(runs) == 1:
                lst, a, b = runs[0]
                return lst[a:b]
            out = []
            for lst, a, b in runs:
                out += lst[a:b]
            return out
        g = self._real_getters                     # made by _plan
        return [float(g[vr]()) for vr in vrs]

    def set_real(self, vrs, values):
        """pythonfmu's set_real without its per-variable type checks (setters looked up once)."""
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        if plan is None:
            plan = self._plan(key, self._real_setter, "target")
        if plan:
            p = 0
            for lst, a, b in plan[1]:
                q = p + b - a
                lst[a:b] = values[p:q]          # the C wrapper passes a list of Python floats
                p = q
            return
        s = self._real_setters                     # made by _plan
        for vr, value in zip(vrs, values):
            s[vr](value)

    def _real_getter(self, vr):
        try:
            g = self._real_getters
        except AttributeError:
            g = self._real_getters = {r: v.getter for r, v in self.vars.items() if isinstance(v, Real)}
        try:
            return g[vr]
        except KeyError:
            raise TypeError(f"Variable with valueReference={vr} is not of type Real!") from None

    def _real_setter(self, vr):
        try:
            s = self._real_setters
        except AttributeError:
            s = self._real_setters = {r: v.setter for r, v in self.vars.items()
                                      if isinstance(v, Real) and v.setter is not None}
        try:
            return s[vr]
        except KeyError:
            raise TypeError(f"Variable with valueReference={vr} is not a settable Real!") from None

    def _plan(self, key, lookup, attr):
        """(hooks, [(list, start, stop)]) for these value references (runs of consecutive elements
        of one list), or () if one is not list-backed."""
        plans = self._get_plans if attr == "source" else self._set_plans
        fns = [lookup(vr) for vr in key]           # raises TypeError for a non-Real reference
        use = os.environ.get("CURVEDRAIL_FMI_PLANS", "1") != "0"   # 0: one getter call per value (tests)
        if use and all(hasattr(f, attr) for f in fns):
            hooks = list(dict.fromkeys(f.before for f in fns if getattr(f, "before", None) is not None))
            runs = []
            for lst, i in (getattr(f, attr) for f in fns):
                if runs and runs[-1][0] is lst and runs[-1][2] == i:
                    runs[-1][2] = i + 1
                else:
                    runs.append([lst, i, i + 1])
            plan = (hooks, [tuple(r) for r in runs])
        else:
            plan = ()
        if len(plans) >= self._MAX_PLANS:
            plans.clear()
        plans[key] = plan
        return plan

    _KINDS = {"real": (Real, float), "int": (Integer, int), "str": (String, str)}

    def register_parameter(self, name: str, store: dict, description: str, kind: str = "real", unit: str = ""):
        """A parameter (fixed, initial exact) whose value lives in ``store[name]``; ``kind``
        'real', 'int' or 'str'; the unit, if given, is appended to the description."""
        cls, conv = self._KINDS[kind]

        def getter():
            return conv(store[name])

        def setter(value):
            store[name] = conv(value)

        desc = f"{description} ({unit})" if unit else description
        self.register_variable(cls(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                   initial=Fmi2Initial.exact, description=desc, getter=getter, setter=setter))

    def register_spec(self, spec, store: dict):
        """The parameter of a ParamSpec (curvedrail.models.train_model.ParamSpec: name, unit, description,
        kind), its value in ``store``."""
        self.register_parameter(spec.name, store, spec.description, spec.kind, spec.unit)

    def register_reals(self, name: str, store: list, description: str, causality: str = "output",
                       shape: tuple | None = None, before=None, offset: int = 0):
        """Real variables over the list ``store``: ``name[i]`` for i = 1..n, or ``name[i,k]`` with
        ``shape`` (n, K), at ``store[offset + (i-1) K + k-1]`` (wheel-major); ``description`` is a
        format string of i (and k). An input is set into the list; an output (initial exact) is
        read from it, after ``before()`` when given (a value computed on first read)."""
        shape = tuple(shape) if shape is not None else (len(store) - offset,)
        K = shape[1] if len(shape) == 2 else 1
        for i in range(1, shape[0] + 1):
            for k in range(1, K + 1):
                label = f"{name}[{i},{k}]" if len(shape) == 2 else f"{name}[{i}]"
                self._register_real(label, description.format(i=i, k=k), causality, store,
                                    offset + (i - 1) * K + (k - 1), before)

    def register_packed(self, name: str, store: list, n: int, K: int, description: str, causality: str = "output",
                        before=None):
        """Real variables ``name[i,k,j]`` (j <= k, 1-based) over ``store`` packed wheel by wheel by
        rows (curvedrail.models.packing.pack_rows: store[(i-1) K (K+1)/2 + k (k-1)/2 + j-1]);
        ``description`` a format string of i, k, j; input or output as :meth:`register_reals`."""
        r = 0
        for i in range(1, n + 1):
            for k in range(1, K + 1):
                for j in range(1, k + 1):
                    self._register_real(f"{name}[{i},{k},{j}]", description.format(i=i, k=k, j=j), causality,
                                        store, r, before)
                    r += 1

    def _register_real(self, label: str, desc: str, causality: str, store: list, idx: int, before=None):
        """A continuous Real over store[idx]: an input (set into the list) or an output (initial
        exact, read after ``before()`` when given)."""
        C, V = Fmi2Causality, Fmi2Variability
        if causality == "input":
            var = Real(label, causality=C.input, variability=V.continuous, description=desc,
                       getter=self._get(store, idx), setter=self._set(store, idx))
        else:
            getter = self._get(store, idx) if before is None else self._get_before(before, store, idx)
            var = Real(label, causality=C.output, variability=V.continuous, initial=Fmi2Initial.exact,
                       description=desc, getter=getter)
        self.register_variable(var)

    def register_outputs(self, rows):
        """Real outputs (initial exact) from rows (name, description, list, index)."""
        for name, desc, lst, i in rows:
            self._register_real(name, desc, "output", lst, i)

    @staticmethod
    def _get(lst, i):
        def getter():
            return lst[i]
        getter.source = (lst, i)
        return getter

    @staticmethod
    def _get_before(hook, lst, i):
        """Getter of lst[i] that first calls ``hook`` (once per get_real call in a plan)."""
        def getter():
            hook()
            return lst[i]
        getter.source, getter.before = (lst, i), hook
        return getter

    @staticmethod
    def _set(lst, i):
        def setter(value):
            lst[i] = float(value)
        setter.target = (lst, i)
        return setter

    def log_error(self, msg):
        self.log(escape(msg), Fmi2Status.error)

    def log_info(self, msg):
        self.log(escape(msg), Fmi2Status.ok)

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_model"] = self.model.get_state() if getattr(self, "model", None) is not None else None
        state["_attrs"] = {name: (list(v) if isinstance(v := getattr(self, name), list) else v) for name in self.STATE}
        return state

    def _set_fmu_state(self, state):
        state = dict(state)
        model = state.pop("_model", None)
        attrs = state.pop("_attrs", {})
        super()._set_fmu_state(state)
        if model is not None and getattr(self, "model", None) is not None:
            self.model.set_state(model)
        for name, value in attrs.items():
            current = getattr(self, name)
            if isinstance(current, list):
                current[:] = value          # getters hold references to these lists
            else:
                setattr(self, name, value)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        return pickle.loads(state)
