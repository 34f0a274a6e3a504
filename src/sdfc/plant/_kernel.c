/* Compiled hot path of sdfc.plant.arm.ArmPlant: step() and the plain path of sensor_frames().
 *
 * Built and loaded by sdfc/plant/kernel.py (which documents the why and the build flags); the
 * Python code in arm.py is the reference. This file does exactly what the inlined loops of
 * ArmPlant.step / ArmPlant.sensor_frames do, with the same doubles in the same operation order,
 * compiled without FMA contraction or fast-math and calling libm's sin / cos / exp / log as
 * Python's math module does, so every result is bit-identical to the Python path.
 *
 * The state stays where the Python path keeps it, in the plant's attributes (its __dict__):
 * the winding-current and torque lists are updated in place, q / qd / tick / the Hall sector
 * cache are stored as the Python code stores them. So any tick can run either path, and a tick
 * that this kernel does not handle is handed back untouched: step() returns False (the caller
 * then runs the Python step), sensor_frames() returns None (the caller runs the Python frames).
 * Handed back: faults active (obstacles, external torques, Hall faults, current drift), duties
 * that are not 7 plain numbers (list / tuple of float, int or numpy.float64, or a 1-D float64
 * buffer), anything non-finite where Python would raise or where a NaN could go another way
 * (NaN duty, log domain, sin of inf, round of NaN), state attributes of an unexpected type.
 * Callbacks into the plant's own Python methods: _contact_free (outside the contact-free ball),
 * _draw_noise_block and _draw_glitches (at the tick boundary, as step() does).
 *
 * Issue-13 effects (sdfc/plant/effects.py; cogging, harmonic-drive friction, LuGre, cable harness,
 * Hall phase offset): when the plant has any of them on (ArmPlant._effects_on) the kernel gets their
 * constants and runs effects_joint() per joint, the same expressions as effects.joint_tick in the
 * same order, after (M1) and with (M2) at the offset motor angle, as ArmPlant._step_effects does;
 * it writes the tick's dof_frictionloss / dof_damping into both models and keeps the effect state
 * (_gear_dtemp_k, _lugre_z, _cable_h, _tau_cable, _damping) where the Python path keeps it.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define NJ 7               /* joints (arm.N_JOINTS) */
#define NOISE_BLOCK 1024   /* arm._NOISE_BLOCK */

static const int SECTOR_CODES[6] = {1, 3, 2, 6, 4, 5};   /* hall.SECTOR_CODES */

/* interned attribute names of the plant's state */
static PyObject *s_tick, *s_i, *s_i_avg, *s_tau_motor, *s_tau_fric, *s_faults_on, *s_tau_ext_nonzero,
    *s_guard_q, *s_guard_radius, *s_q_geom, *s_qd_prev, *s_glitch_pending, *s_frames_tick, *s_frames,
    *s_plain_frames, *s_noise_scaled, *s_hall_cache, *s_contact_free, *s_draw_noise_block, *s_draw_glitches,
    *s_gear_dtemp, *s_lugre_z, *s_cable_h, *s_tau_cable, *s_damping, *s_defl, *s_play;

/* one joint's effect constants: effects.EffectConsts, in its field order */
#define NFX 24
typedef struct {
    double delta_m, cog_gain, cog_k, wg_amp, wg_phase, temp_coeff, th_decay, th_in, load_coeff, motor_coulomb,
        gear_breakaway, gear_coulomb, asymmetry, motor_viscous, gear_viscous, inv_vs, lugre, sigma0, sigma1,
        cable_k, cable_q0, cable_h, cable_kh, dt;
} Effects;
/* one joint's (T1) constants: compliance.ComplianceConsts, in its field order */
#define NCO 12
typedef struct {
    double k1, k2, k3, t1, t2, half_loss, te_out, te_out_phase, te_wg, te_wg_phase, ratio, delta_m;
} Compliance;
static PyObject *math_dist;          /* math.dist: the exact guard decision near a tie */
static PyTypeObject *np_float64;     /* numpy.float64 (a float subclass with float's layout), or NULL */

typedef struct {
    PyObject_HEAD
    PyObject *plant_ref;             /* weak reference to the ArmPlant (which owns this kernel); its
                                        attributes are the state */
    PyObject *model_obj, *model_free_obj, *data_obj;   /* kept alive: the pointers below are theirs */
    const mjModel *m, *m_free;       /* the model, and its copy with collision detection off */
    mjData *d;
    /* (M1) (M2) (M3) (F1): ArmPlant._step_consts, per joint */
    double r[NJ], v_bus[NJ], k_t[NJ], res[NJ], neg_lim[NJ], lim[NJ], decay[NJ], avg_gain[NJ];
    double a[NJ], k[NJ], dt[NJ], gain[NJ], inv_vs[NJ], bias[NJ], slide_pos[NJ], slide_neg[NJ];
    double gap_pos[NJ], gap_neg[NJ];
    double tau[NJ];                  /* BldcMotor._tau = L/R [s] (current-limit branch) */
    PyObject *lim_obj[NJ], *neg_lim_obj[NJ];   /* the limit objects the Python path stores as the current */
    /* (C1): ArmPlant._sensor_consts */
    double offset[NJ], lsb[NJ], max_code[NJ], cs_gain[NJ];   /* cs_gain: CurrentSensor.gain [-] */
    PyObject *table[NJ];             /* interned frames: table[code][adc_code] */
    /* Hall sensors (HallSensor.sector_bounds) */
    double inv_res[NJ], hres[NJ], phase[NJ];   /* phase: HallSensor.phase_offset [sector] */
    long edges[NJ];
    double *errs[NJ];
    PyObject *sector_bounds[NJ];     /* the Python method, for arguments it cannot take in C */
    PyObject *frame_type;            /* SensorFrame */
    PyObject *noise_obj;             /* the plant's _noise_scaled array whose buffer is held ... */
    Py_buffer noise_view;            /* ... here (its rows are read in place) */
    int fx_on;                       /* issue-13 effects on (ArmPlant._effects_on) */
    Effects fx[NJ];
    int co_on;                       /* (T1) on some joint (ArmPlant._compliance_on; then fx_on too) */
    int co_joint[NJ];                /* (T1) on this joint */
    Compliance co[NJ];
    double armature[NJ];             /* r^2 J_rotor [kg*m^2] (ArmPlant._armature) */
    int rows_in_order;               /* ArmPlant._friction_rows_in_dof_order */
    unsigned long long n_step, n_step_py, n_free, n_full, n_frames, n_frames_py;
} Kernel;

/* -- helpers -------------------------------------------------------------------------------------- */

/* a borrowed attribute of the plant (from its __dict__), NULL (no exception set) when missing */
static inline PyObject *attr(PyObject *dict, PyObject *name) {
    PyObject *o = PyDict_GetItemWithError(dict, name);
    if (o == NULL && PyErr_Occurred()) PyErr_Clear();
    return o;
}

/* a number the Python arithmetic would convert the same way: float (or float64) or int */
static inline int as_double(PyObject *o, double *out) {
    if (PyFloat_Check(o)) {   /* float, numpy.float64: the double itself */
        *out = PyFloat_AS_DOUBLE(o);
        return 1;
    }
    if (PyLong_CheckExact(o)) {
        double v = PyLong_AsDouble(o);
        if (v == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            return 0;
        }
        *out = v;
        return 1;
    }
    return 0;
}

static inline int is_true(PyObject *o) {   /* -1: unknown type (hand back) */
    if (o == Py_True) return 1;
    if (o == Py_False) return 0;
    return -1;
}

static inline int exact_list(PyObject *o) {
    return o != NULL && PyList_CheckExact(o) && PyList_GET_SIZE(o) == NJ;
}

static inline long floor_mod(long a, long b) {
    long m = a % b;
    return m < 0 ? m + b : m;
}

/* a buffer format of native float64 */
static int is_native_double(const char *f) {
    return f != NULL && (strcmp(f, "d") == 0 || strcmp(f, "=d") == 0 || strcmp(f, "@d") == 0
                         || strcmp(f, PY_LITTLE_ENDIAN ? "<d" : ">d") == 0);
}

/* duty: 7 numbers, clipped to [-1, 1] as ArmPlant.step does; 0: hand back to Python */
static int read_duty(PyObject *duty, double u[NJ]) {
    if (PyList_CheckExact(duty) || PyTuple_CheckExact(duty)) {
        if (PySequence_Fast_GET_SIZE(duty) != NJ) return 0;
        PyObject **items = PySequence_Fast_ITEMS(duty);
        for (int j = 0; j < NJ; j++) {
            PyObject *o = items[j];
            if (PyFloat_CheckExact(o) || (np_float64 != NULL && Py_IS_TYPE(o, np_float64))) {
                u[j] = PyFloat_AS_DOUBLE(o);
            } else if (PyLong_CheckExact(o)) {
                /* Python compares an int with 1.0 exactly, then clips: -1, 0, 1 stay, the rest clip */
                int overflow;
                long v = PyLong_AsLongAndOverflow(o, &overflow);
                if (v == -1 && PyErr_Occurred()) {
                    PyErr_Clear();
                    return 0;
                }
                u[j] = (overflow > 0 || v > 1) ? 1.0 : (overflow < 0 || v < -1) ? -1.0 : (double)v;
            } else {
                return 0;
            }
        }
    } else if (PyObject_CheckBuffer(duty)) {   /* e.g. a numpy float64 vector */
        Py_buffer view;
        if (PyObject_GetBuffer(duty, &view, PyBUF_FORMAT | PyBUF_STRIDES) < 0) {
            PyErr_Clear();
            return 0;
        }
        int ok = view.ndim == 1 && view.shape[0] == NJ && view.itemsize == 8 && is_native_double(view.format);
        if (ok) {
            const char *p = (const char *)view.buf;
            for (int j = 0; j < NJ; j++) memcpy(&u[j], p + j * view.strides[0], sizeof(double));
        }
        PyBuffer_Release(&view);
        if (!ok) return 0;
    } else {
        return 0;
    }
    for (int j = 0; j < NJ; j++) {   /* the clip of ArmPlant.step (NaN passes, as in Python) */
        if (u[j] > 1.0)
            u[j] = 1.0;
        else if (u[j] < -1.0)
            u[j] = -1.0;
    }
    return 1;
}

/* -- construction ------------------------------------------------------------------------------------ */

static int get_double_item(PyObject *seq, Py_ssize_t i, double *out, const char *what) {
    PyObject *o = PySequence_GetItem(seq, i);
    if (o == NULL) return 0;
    double v = PyFloat_AsDouble(o);
    Py_DECREF(o);
    if (v == -1.0 && PyErr_Occurred()) {
        PyErr_Format(PyExc_TypeError, "kernel: %s[%zd] is not a number", what, i);
        return 0;
    }
    *out = v;
    return 1;
}

static void *mj_pointer(PyObject *obj) {
    PyObject *addr = PyObject_GetAttrString(obj, "_address");
    if (addr == NULL) return NULL;
    void *p = PyLong_AsVoidPtr(addr);
    Py_DECREF(addr);
    if (p == NULL && !PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: null MuJoCo pointer");
    return p;
}

/* Kernel(plant, model, model_nocontact, data, step_consts, taus, sensor_consts, halls, frame_type[, effects])
 *   step_consts: ArmPlant._step_consts (7 tuples of 18); taus: 7 BldcMotor._tau;
 *   sensor_consts: ArmPlant._sensor_consts (7 tuples (offset, lsb, max_code, table, gain));
 *   halls: 7 tuples (inv_res, resolution, edges_per_rev, edge_errors, sector_bounds method, phase_offset);
 *   effects: None (all off) or 7 effects.EffectConsts (24 numbers each). */
static int Kernel_init(Kernel *self, PyObject *args, PyObject *kwds) {
    PyObject *plant, *model, *model_free, *data, *step_consts, *taus, *sensor_consts, *halls, *frame_type,
        *effects = Py_None, *compliance = Py_None;
    if (!PyArg_ParseTuple(args, "OOOOOOOOO|OO:Kernel", &plant, &model, &model_free, &data, &step_consts, &taus,
                          &sensor_consts, &halls, &frame_type, &effects, &compliance))
        return -1;
    if (self->plant_ref != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "kernel: already initialised");
        return -1;
    }
    PyObject *dict = PyObject_GenericGetDict(plant, NULL);
    if (dict == NULL) return -1;
    int plain_dict = PyDict_CheckExact(dict);
    Py_DECREF(dict);
    if (!plain_dict) {
        PyErr_SetString(PyExc_TypeError, "kernel: the plant's __dict__ is not a dict");
        return -1;
    }
    /* weak: the plant holds this kernel, a strong reference back would make every plant a cycle
       that only the cyclic garbage collector frees (with its MuJoCo model and data) */
    if ((self->plant_ref = PyWeakref_NewRef(plant, NULL)) == NULL) return -1;
    Py_INCREF(model);
    self->model_obj = model;
    Py_INCREF(model_free);
    self->model_free_obj = model_free;
    Py_INCREF(data);
    self->data_obj = data;
    Py_INCREF(frame_type);
    self->frame_type = frame_type;
    if ((self->m = mj_pointer(model)) == NULL || (self->m_free = mj_pointer(model_free)) == NULL
        || (self->d = mj_pointer(data)) == NULL)
        return -1;
    if (self->m->nq != NJ || self->m->nv != NJ || self->m_free->nv != NJ) {
        PyErr_SetString(PyExc_ValueError, "kernel: the model must have 7 hinge dofs");
        return -1;
    }
    if (PySequence_Size(step_consts) != NJ || PySequence_Size(taus) != NJ || PySequence_Size(sensor_consts) != NJ
        || PySequence_Size(halls) != NJ) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: need 7 joints of constants");
        return -1;
    }
    for (Py_ssize_t j = 0; j < NJ; j++) {
        PyObject *c = PySequence_GetItem(step_consts, j);
        if (c == NULL) return -1;
        double *dst[18] = {&self->r[j], &self->v_bus[j], &self->k_t[j], &self->res[j], &self->neg_lim[j],
                           &self->lim[j], &self->decay[j], &self->avg_gain[j], &self->a[j], &self->k[j],
                           &self->dt[j], &self->gain[j], &self->inv_vs[j], &self->bias[j], &self->slide_pos[j],
                           &self->slide_neg[j], &self->gap_pos[j], &self->gap_neg[j]};
        int ok = PySequence_Size(c) == 18;
        for (Py_ssize_t i = 0; ok && i < 18; i++) ok = get_double_item(c, i, dst[i], "step_consts");
        if (ok) {
            self->neg_lim_obj[j] = PySequence_GetItem(c, 4);
            self->lim_obj[j] = PySequence_GetItem(c, 5);
            ok = self->neg_lim_obj[j] != NULL && self->lim_obj[j] != NULL;
        }
        Py_DECREF(c);
        if (!ok) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: step_consts: need 18 numbers");
            return -1;
        }
        if (!get_double_item(taus, j, &self->tau[j], "taus")) return -1;

        c = PySequence_GetItem(sensor_consts, j);
        if (c == NULL) return -1;
        ok = PySequence_Size(c) == 5 && get_double_item(c, 0, &self->offset[j], "sensor_consts")
             && get_double_item(c, 1, &self->lsb[j], "sensor_consts")
             && get_double_item(c, 2, &self->max_code[j], "sensor_consts")
             && get_double_item(c, 4, &self->cs_gain[j], "sensor_consts");
        if (ok) {
            self->table[j] = PySequence_GetItem(c, 3);
            ok = self->table[j] != NULL && PyList_CheckExact(self->table[j]) && PyList_GET_SIZE(self->table[j]) == 8;
            for (Py_ssize_t code = 0; ok && code < 8; code++) {
                PyObject *row = PyList_GET_ITEM(self->table[j], code);
                ok = PyList_CheckExact(row) && (double)PyList_GET_SIZE(row) == self->max_code[j] + 1.0;
            }
        }
        Py_DECREF(c);
        if (!ok) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: sensor_consts: bad frame table");
            return -1;
        }

        c = PySequence_GetItem(halls, j);
        if (c == NULL) return -1;
        double edges;
        ok = PySequence_Size(c) == 6 && get_double_item(c, 0, &self->inv_res[j], "halls")
             && get_double_item(c, 1, &self->hres[j], "halls") && get_double_item(c, 2, &edges, "halls")
             && get_double_item(c, 5, &self->phase[j], "halls");
        PyObject *errs = ok ? PySequence_GetItem(c, 3) : NULL;
        if (errs != NULL) {
            self->edges[j] = (long)edges;
            ok = edges >= 6.0 && (double)self->edges[j] == edges && PySequence_Size(errs) == self->edges[j];
            if (ok) {
                self->errs[j] = PyMem_Calloc((size_t)self->edges[j], sizeof(double));
                ok = self->errs[j] != NULL;
                for (Py_ssize_t e = 0; ok && e < self->edges[j]; e++)
                    ok = get_double_item(errs, e, &self->errs[j][e], "edge_errors");
            }
            Py_DECREF(errs);
        } else {
            ok = 0;
        }
        if (ok) {
            self->sector_bounds[j] = PySequence_GetItem(c, 4);
            ok = self->sector_bounds[j] != NULL;
        }
        Py_DECREF(c);
        if (!ok) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: halls: bad sensor constants");
            return -1;
        }
    }
    self->fx_on = effects != Py_None;
    if (self->fx_on) {
        if (PySequence_Size(effects) != NJ) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: effects: need 7 joints");
            return -1;
        }
        for (Py_ssize_t j = 0; j < NJ; j++) {
            PyObject *c = PySequence_GetItem(effects, j);
            if (c == NULL) return -1;
            double *dst = (double *)&self->fx[j];
            int ok = PySequence_Size(c) == NFX;
            for (Py_ssize_t i = 0; ok && i < NFX; i++) ok = get_double_item(c, i, &dst[i], "effects");
            Py_DECREF(c);
            if (!ok) {
                if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: effects: need 24 numbers a joint");
                return -1;
            }
        }
    }
    /* (T1): (per-joint ComplianceConsts or None, armature list, friction rows in dof order) */
    self->co_on = compliance != Py_None;
    if (self->co_on) {
        PyObject *consts = NULL, *arm = NULL, *in_order = NULL;
        int ok = self->fx_on && PyTuple_Check(compliance) && PyTuple_GET_SIZE(compliance) == 3;
        if (ok) {
            consts = PyTuple_GET_ITEM(compliance, 0);
            arm = PyTuple_GET_ITEM(compliance, 1);
            in_order = PyTuple_GET_ITEM(compliance, 2);
            ok = PySequence_Size(consts) == NJ && PySequence_Size(arm) == NJ && PyBool_Check(in_order);
        }
        if (!ok) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: compliance: need (7 consts, 7 armatures, bool) with effects");
            return -1;
        }
        self->rows_in_order = in_order == Py_True;
        for (Py_ssize_t j = 0; j < NJ; j++) {
            if (!get_double_item(arm, j, &self->armature[j], "armature")) return -1;
            PyObject *c = PySequence_GetItem(consts, j);
            if (c == NULL) return -1;
            self->co_joint[j] = c != Py_None;
            int good = 1;
            if (self->co_joint[j]) {
                double *dst = (double *)&self->co[j];
                good = PySequence_Size(c) == NCO;
                for (Py_ssize_t i = 0; good && i < NCO; i++) good = get_double_item(c, i, &dst[i], "compliance");
            }
            Py_DECREF(c);
            if (!good) {
                if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "kernel: compliance: need 12 numbers a joint");
                return -1;
            }
        }
    }
    return 0;
}

/* -- (T1) gear compliance: compliance.py, the same expressions in the same order -------------------------- */
static inline double co_elastic(const Compliance *c, double tau) {   /* elastic_deflection */
    if (!(c->k1 > 0.0)) return 0.0;
    const double a = fabs(tau);
    double d = (a < c->t1 ? a : c->t1) / c->k1;   /* min(a, t1): a when equal, the same value */
    if (a > c->t1) d += ((a < c->t2 ? a : c->t2) - c->t1) / c->k2;
    if (a > c->t2) d += (a - c->t2) / c->k3;
    return tau >= 0.0 ? d : -d;
}

static inline double co_play(double p, double x, double w) {   /* play */
    if (x - p > w) return x - w;
    if (p - x > w) return x + w;
    return p;
}

static inline double co_te(const Compliance *c, double q) {   /* transmission_error */
    double te = 0.0;
    if (c->te_out > 0.0) te += c->te_out * sin(q + c->te_out_phase);
    if (c->te_wg > 0.0) te += c->te_wg * sin(2.0 * (c->ratio * q + c->delta_m) + c->te_wg_phase);
    return te;
}

static int Kernel_traverse(Kernel *self, visitproc visit, void *arg) {
    Py_VISIT(self->plant_ref);
    Py_VISIT(self->model_obj);
    Py_VISIT(self->model_free_obj);
    Py_VISIT(self->data_obj);
    Py_VISIT(self->frame_type);
    Py_VISIT(self->noise_obj);
    for (int j = 0; j < NJ; j++) {
        Py_VISIT(self->lim_obj[j]);
        Py_VISIT(self->neg_lim_obj[j]);
        Py_VISIT(self->table[j]);
        Py_VISIT(self->sector_bounds[j]);
    }
    return 0;
}

static int Kernel_clear(Kernel *self) {
    self->m = self->m_free = NULL;
    self->d = NULL;
    Py_CLEAR(self->plant_ref);
    Py_CLEAR(self->model_obj);
    Py_CLEAR(self->model_free_obj);
    Py_CLEAR(self->data_obj);
    Py_CLEAR(self->frame_type);
    if (self->noise_obj != NULL) {
        PyBuffer_Release(&self->noise_view);
        Py_CLEAR(self->noise_obj);
    }
    for (int j = 0; j < NJ; j++) {
        Py_CLEAR(self->lim_obj[j]);
        Py_CLEAR(self->neg_lim_obj[j]);
        Py_CLEAR(self->table[j]);
        Py_CLEAR(self->sector_bounds[j]);
    }
    return 0;
}

static void Kernel_dealloc(Kernel *self) {
    PyObject_GC_UnTrack(self);
    Kernel_clear(self);
    for (int j = 0; j < NJ; j++) {
        PyMem_Free(self->errs[j]);
        self->errs[j] = NULL;
    }
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* -- step ------------------------------------------------------------------------------------------------ */

static PyObject *new_float_list(const double *v) {
    PyObject *list = PyList_New(NJ);
    if (list == NULL) return NULL;
    for (int j = 0; j < NJ; j++) {
        PyObject *f = PyFloat_FromDouble(v[j]);
        if (f == NULL) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SET_ITEM(list, j, f);
    }
    return list;
}

/* replace list[j] by obj (a new reference), 0 on error */
static inline int put(PyObject *list, int j, PyObject *obj) {
    if (obj == NULL) return 0;
    PyObject *old = PyList_GET_ITEM(list, j);
    PyList_SET_ITEM(list, j, obj);
    Py_XDECREF(old);
    return 1;
}

/* list[j] = v (a new float). With obj: list[j] = obj (the limit object the Python path stores
 * as the current while chopping). 0 on error. (Python floats are immutable: the kernel never
 * overwrites one in place, even where no one else could see it; that would save ~0.5 us a tick.) */
static inline int set_float(PyObject *list, int j, double v, PyObject *obj) {
    if (obj != NULL) {
        Py_INCREF(obj);
        return put(list, j, obj);
    }
    return put(list, j, PyFloat_FromDouble(v));
}

/* plant.<name> = a list of the 7 values: the current list refilled (with new floats) when only
 * the plant holds it, else a new list (e.g. _guard_q aliases _q_geom after a guard update).
 * fresh: a list already made for a Python call this tick (stored as it is). 0 on error. */
static int store_list(PyObject *dict, PyObject *name, const double *v, PyObject *fresh) {
    if (fresh == NULL) {
        PyObject *cur = attr(dict, name);
#ifndef Py_GIL_DISABLED
        if (exact_list(cur) && Py_REFCNT(cur) == 1) {
            for (int j = 0; j < NJ; j++)
                if (!set_float(cur, j, v[j], NULL)) return 0;
            return 1;
        }
#endif
        PyObject *list = new_float_list(v);
        if (list == NULL) return 0;
        int st = PyDict_SetItem(dict, name, list);
        Py_DECREF(list);
        return st == 0;
    }
    return PyDict_SetItem(dict, name, fresh) == 0;
}

/* The contact guard's test, math.dist(q, guard_q) < radius, with math.dist's own answer: the plain
 * sum of squares is within a few ulps of it, so it decides alone unless the two are within 1e-13
 * (relative) of each other or the sum under/overflows; then math.dist itself is asked.
 * 1: inside, 0: outside, -1: error. *q_list: the list of q made for a Python call, or left NULL. */
static int inside_guard_ball(PyObject *guard_q, double radius, const double qv[NJ], PyObject **q_list) {
    double s = 0.0;
    int exact = 0;
    for (int j = 0; j < NJ; j++) {
        double g;
        if (!as_double(PyList_GET_ITEM(guard_q, j), &g)) {
            exact = 1;
            break;
        }
        double e = qv[j] - g;
        s += e * e;
    }
    if (!exact) {
        if (s > 1e-280 && s < 1e280) {
            double dd = sqrt(s);
            if (dd < radius * (1.0 - 1e-13)) return 1;
            if (dd > radius * (1.0 + 1e-13)) return 0;
        } else if (s == 0.0 && radius > 0.0) {
            return 1;   /* q == guard_q: distance 0 exactly */
        }
    }
    if (*q_list == NULL && (*q_list = new_float_list(qv)) == NULL) return -1;
    PyObject *args[2] = {*q_list, guard_q};
    PyObject *dist = PyObject_Vectorcall(math_dist, args, 2, NULL);
    if (dist == NULL) return -1;
    PyObject *rad = PyFloat_FromDouble(radius);
    if (rad == NULL) {
        Py_DECREF(dist);
        return -1;
    }
    int inside = PyObject_RichCompareBool(dist, rad, Py_LT);
    Py_DECREF(dist);
    Py_DECREF(rad);
    return inside;
}

/* effects.joint_tick for joint j: the same expressions in the same order. Inputs as there; out:
 * tm (in: motor torque at the joint with (M2), out: + cogging), tf, tc, frictionloss, damping and
 * the state dtemp / z / h (in and out). 0: a value Python would raise on (hand the tick back). */
static int effects_joint(const Effects *c, double q, double v, double theta_m, double w_m, double *tm, double *tf,
                         double *tc, double *frictionloss, double *damping, double *dtemp, double *z, double *h) {
    double t = *tm;
    if (c->cog_gain != 0.0) {   /* (G4) */
        const double x0 = c->cog_k * theta_m;
        const double dx = c->cog_k * w_m * c->dt;
        if (-1e-9 < dx && dx < 1e-9) {
            if (!isfinite(x0)) return 0;
            t = t + c->cog_gain * sin(x0);
        } else {
            const double x1 = x0 + dx;
            if (!isfinite(x0) || !isfinite(x1)) return 0;
            t = t + c->cog_gain * ((cos(x0) - cos(x1)) / dx);
        }
    }
    double f = 1.0;
    if (c->wg_amp != 0.0) {     /* (H2) */
        const double arg = 2.0 * theta_m + c->wg_phase;
        if (!isfinite(arg)) return 0;
        f = 1.0 + c->wg_amp * cos(arg);
    }
    if (c->temp_coeff != 0.0) f = f * exp(-c->temp_coeff * *dtemp);   /* (H3) */
    const double load = c->load_coeff * fabs(t);                       /* (H1) */
    const double fb = f * c->gear_breakaway;
    const double fc = f * c->gear_coulomb;
    const double ap = 1.0 + c->asymmetry;
    const double an = 1.0 - c->asymmetry;
    const double sp = c->motor_coulomb + fb * ap;
    const double sn = c->motor_coulomb + fb * an;
    const double cp = c->motor_coulomb + fc * ap;
    const double cn = c->motor_coulomb + fc * an;
    const double bg = f * c->gear_viscous;
    *damping = c->motor_viscous + bg;
    const double x = v * c->inv_vs;
    const double e = (-6.0 <= x && x <= 6.0) ? exp(-x * x) : 0.0;
    const double z0 = *z;
    double z1;
    if (c->lugre == 0.0) {
        *frictionloss = 0.5 * (sp + sn) + load;
        const double bias = 0.5 * (sn - sp);
        if (v > 0.0)
            *tf = bias + (sp - cp) * (1.0 - e);
        else if (v < 0.0)
            *tf = bias - (sn - cn) * (1.0 - e);
        else
            *tf = bias;
        z1 = z0;
    } else {                    /* (L1) */
        *frictionloss = 0.0;
        double g;
        if (v > 0.0)
            g = cp + (sp - cp) * e + load;
        else if (v < 0.0)
            g = cn + (sn - cn) * e + load;
        else
            g = 0.0;
        if (v == 0.0) {
            z1 = z0;
        } else if (g > 0.0) {
            const double zss = v > 0.0 ? g / c->sigma0 : -(g / c->sigma0);
            z1 = zss + (z0 - zss) * exp(-(c->sigma0 * fabs(v) * c->dt) / g);
        } else {
            z1 = 0.0;
        }
        *tf = -(c->sigma0 * z1 + c->sigma1 * ((z1 - z0) / c->dt));
    }
    double p;
    if (v > 0.0)
        p = v * (fc * ap + (fb - fc) * ap * e + load + bg * v);
    else if (v < 0.0)
        p = -v * (fc * an + (fb - fc) * an * e + load - bg * v);
    else
        p = 0.0;
    *dtemp = *dtemp * c->th_decay + c->th_in * p;
    if (c->cable_k != 0.0 || c->cable_h != 0.0) {   /* (K1) */
        double hh = *h + c->cable_kh * (v * c->dt);
        if (hh > c->cable_h)
            hh = c->cable_h;
        else if (hh < -c->cable_h)
            hh = -c->cable_h;
        *h = hh;
        *tc = -(c->cable_k * (q - c->cable_q0) + hh);
    } else {
        *tc = 0.0;
    }
    *z = z1;
    *tm = t;
    return 1;
}

/* the 7 doubles of a plant list attribute (exact list of floats / ints), 0: not that */
static int read_list(PyObject *dict, PyObject *name, double out[NJ]) {
    PyObject *l = attr(dict, name);
    if (!exact_list(l)) return 0;
    for (int j = 0; j < NJ; j++)
        if (!as_double(PyList_GET_ITEM(l, j), &out[j])) return 0;
    return 1;
}

/* Kernel.step for the plant (alive) and its __dict__ */
static PyObject *step_impl(Kernel *self, PyObject *plant, PyObject *dict, PyObject *duty) {
    double u[NJ];
    if (!read_duty(duty, u)) goto python;
    PyObject *faults_on = attr(dict, s_faults_on), *tau_ext_nonzero = attr(dict, s_tau_ext_nonzero);
    if (faults_on == NULL || tau_ext_nonzero == NULL || is_true(faults_on) != 0 || is_true(tau_ext_nonzero) != 0)
        goto python;   /* fault forces, or the tick that clears their truth: the Python step */
    PyObject *i_list = attr(dict, s_i), *i_avg_list = attr(dict, s_i_avg), *tm_list = attr(dict, s_tau_motor),
             *tf_list = attr(dict, s_tau_fric);
    PyObject *guard_q = attr(dict, s_guard_q), *guard_radius = attr(dict, s_guard_radius),
             *tick_obj = attr(dict, s_tick);
    if (!exact_list(i_list) || !exact_list(i_avg_list) || !exact_list(tm_list) || !exact_list(tf_list)
        || !exact_list(guard_q) || guard_radius == NULL || tick_obj == NULL || !PyLong_CheckExact(tick_obj))
        goto python;
    double radius;
    if (!as_double(guard_radius, &radius)) goto python;
    int overflow;
    long tick = PyLong_AsLongAndOverflow(tick_obj, &overflow);
    if (overflow || tick < 0 || tick == LONG_MAX) {
        PyErr_Clear();
        goto python;
    }

    const mjtNum *qpos = self->d->qpos, *qvel = self->d->qvel;
    double q[NJ], qd[NJ], i_new[NJ], i_avg[NJ], tm[NJ], tf[NJ];
    /* issue-13 effect state (start of the tick, updated to its end) and outputs */
    double dtemp[NJ], zs[NJ], hs[NJ], tc[NJ], fl[NJ], damp[NJ];
    const int fx_on = self->fx_on, co_on = self->co_on;
    if (fx_on && (!read_list(dict, s_gear_dtemp, dtemp) || !read_list(dict, s_lugre_z, zs)
                  || !read_list(dict, s_cable_h, hs)))
        goto python;
    double defl[NJ], play[NJ];   /* (T1) state at the start of the tick */
    if (co_on && (!read_list(dict, s_defl, defl) || !read_list(dict, s_play, play)))
        goto python;
    PyObject *i_obj[NJ], *i_avg_obj[NJ];   /* the limit object stored as the current (chopping), or NULL */
    for (int j = 0; j < NJ; j++) {
        const double qj = q[j] = qpos[j], vj = qd[j] = qvel[j];
        const double r = self->r[j];
        double i0;
        if (!as_double(PyList_GET_ITEM(i_list, j), &i0)) goto python;
        i_obj[j] = i_avg_obj[j] = NULL;
        const double w_m = r * vj;
        /* (M1) over the tick, exact (BldcMotor.advance) */
        const double i_inf = (u[j] * self->v_bus[j] - self->k_t[j] * w_m) / self->res[j];
        if (self->neg_lim[j] <= i_inf && i_inf <= self->lim[j]) {
            const double dev = i0 - i_inf;
            i_new[j] = i_inf + dev * self->decay[j];
            i_avg[j] = i_inf + dev * self->avg_gain[j];
        } else {
            /* BldcMotor.advance's current-limit branch; NaN (duty or speed) goes to Python */
            if (i_inf != i_inf) goto python;
            const int pos = i_inf > 0.0;
            const double cap = pos ? self->lim[j] : -self->lim[j];
            PyObject *cap_obj = pos ? self->lim_obj[j] : self->neg_lim_obj[j];
            if (cap > 0.0 ? (i0 >= cap) : (i0 <= cap)) {
                i_new[j] = i_avg[j] = cap;
                i_obj[j] = i_avg_obj[j] = cap_obj;
            } else {
                const double dt = self->dt[j], tau = self->tau[j];
                const double den = i0 - i_inf;
                if (den == 0.0) goto python;   /* Python: ZeroDivisionError */
                const double ratio = (cap - i_inf) / den;   /* exp(-t_hit/tau), in (0, 1) */
                if (!(ratio > 0.0)) goto python;            /* Python: math domain error (or NaN) */
                const double t_hit = -tau * log(ratio);
                if (t_hit >= dt) {
                    const double dev = i0 - i_inf;
                    i_new[j] = i_inf + dev * self->decay[j];
                    i_avg[j] = i_inf + dev * self->avg_gain[j];
                } else {
                    const double charge = i_inf * t_hit + (i0 - i_inf) * tau * (1.0 - ratio) + cap * (dt - t_hit);
                    i_new[j] = cap;
                    i_obj[j] = cap_obj;
                    i_avg[j] = charge / dt;
                }
            }
        }
        if (fx_on) {   /* ArmPlant._step_effects: (M2) at theta_m, then effects.joint_tick */
            const double theta_m = (co_on ? r * (qj + defl[j]) : r * qj) + self->fx[j].delta_m;   /* (T1) */
            const double a = self->a[j];
            double rf = 1.0;   /* BldcMotor.ripple_factor(theta_m, w_m) */
            if (a != 0.0) {
                const double k = self->k[j];
                const double x0 = k * theta_m;
                const double dx = k * w_m * self->dt[j];
                if (-1e-9 < dx && dx < 1e-9) {
                    if (!isfinite(x0)) goto python;
                    rf = 1.0 + a * cos(x0);
                } else {
                    const double x1 = x0 + dx;
                    if (!isfinite(x0) || !isfinite(x1)) goto python;
                    rf = 1.0 + a * (sin(x1) - sin(x0)) / dx;
                }
            }
            tm[j] = self->gain[j] * i_avg[j] * rf;
            if (!effects_joint(&self->fx[j], qj, vj, theta_m, w_m, &tm[j], &tf[j], &tc[j], &fl[j], &damp[j],
                               &dtemp[j], &zs[j], &hs[j]))
                goto python;
            continue;
        }
        /* (M3) with the mean ripple factor of (M2) (BldcMotor.ripple_factor) */
        const double a = self->a[j];
        if (a == 0.0) {
            tm[j] = self->gain[j] * i_avg[j];
        } else {
            const double k = self->k[j];
            const double x0 = k * (r * qj);
            const double dx = k * w_m * self->dt[j];
            if (-1e-9 < dx && dx < 1e-9) {
                if (!isfinite(x0)) goto python;   /* Python: math.cos(inf) raises */
                tm[j] = self->gain[j] * i_avg[j] * (1.0 + a * cos(x0));
            } else {
                const double x1 = x0 + dx;
                if (!isfinite(x0) || !isfinite(x1)) goto python;   /* Python: math.sin(inf) raises */
                tm[j] = self->gain[j] * i_avg[j] * (1.0 + a * (sin(x1) - sin(x0)) / dx);
            }
        }
        /* (F1): bias + Stribeck part for qfrc_applied (JointFriction.applied) */
        const double x = vj * self->inv_vs[j];
        if (x > 6.0)
            tf[j] = self->slide_pos[j];
        else if (x < -6.0)
            tf[j] = self->slide_neg[j];
        else if (vj > 0.0)
            tf[j] = self->bias[j] + self->gap_pos[j] * (1.0 - exp(-x * x));
        else if (vj < 0.0)
            tf[j] = self->bias[j] - self->gap_neg[j] * (1.0 - exp(-x * x));
        else
            tf[j] = self->bias[j];
    }

    /* commit: from here on the tick is this kernel's */
    self->n_step++;
    for (int j = 0; j < NJ; j++) {
        if (!set_float(i_list, j, i_new[j], i_obj[j]) || !set_float(i_avg_list, j, i_avg[j], i_avg_obj[j])
            || !set_float(tm_list, j, tm[j], NULL) || !set_float(tf_list, j, tf[j], NULL))
            return NULL;
    }
    mjtNum *qfrc = self->d->qfrc_applied;
    if (fx_on) {
        mjModel *mm = (mjModel *)self->m, *mf = (mjModel *)self->m_free;   /* the plant's own models */
        for (int j = 0; j < NJ; j++) {
            qfrc[j] = tm[j] + tf[j] + tc[j];
            mm->dof_frictionloss[j] = mf->dof_frictionloss[j] = fl[j];
            mm->dof_damping[j] = mf->dof_damping[j] = damp[j];
        }
        if (!store_list(dict, s_gear_dtemp, dtemp, NULL) || !store_list(dict, s_lugre_z, zs, NULL)
            || !store_list(dict, s_cable_h, hs, NULL) || !store_list(dict, s_tau_cable, tc, NULL)
            || !store_list(dict, s_damping, damp, NULL))
            return NULL;
    } else {
        for (int j = 0; j < NJ; j++) qfrc[j] = tm[j] + tf[j];
    }
    PyObject *q_list = NULL;   /* made only when Python code needs q as a list */
    int free_of_contact = inside_guard_ball(guard_q, radius, q, &q_list);
    if (free_of_contact == 0) {   /* outside the last contact-free ball: ArmPlant._contact_free(q) */
        if (q_list == NULL && (q_list = new_float_list(q)) == NULL) return NULL;
        PyObject *res = PyObject_CallMethodOneArg(plant, s_contact_free, q_list);
        free_of_contact = res == NULL ? -1 : PyObject_IsTrue(res);
        Py_XDECREF(res);
    }
    if (free_of_contact < 0) goto error;
    if (free_of_contact) {
        self->n_free++;
        mj_step(self->m_free, self->d);   /* no contact possible at q: same step */
    } else {
        self->n_full++;
        mj_step(self->m, self->d);
    }
    /* _q_geom = q (the configuration geom_xpos now belongs to), _qd_prev = qd */
    if (!store_list(dict, s_q_geom, q, q_list) || !store_list(dict, s_qd_prev, qd, NULL)) goto error;
    if (co_on) {   /* ArmPlant._after_step_deflection(qd): (T2), then (T1) */
        const mjData *d = self->d;
        double cons[NJ] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        if (self->rows_in_order && d->nf == NJ) {
            for (int j = 0; j < NJ; j++) cons[j] = d->efc_force[d->ne + j];
        } else {   /* _friction_constraint_forces: the frictionloss rows, in row order */
            for (int row = 0; row < d->nefc; row++)
                if (d->efc_type[row] == mjCNSTR_FRICTION_DOF) cons[d->efc_id[row]] += d->efc_force[row];
        }
        double defl_new[NJ];
        for (int j = 0; j < NJ; j++) {
            const double v = d->qvel[j];
            const double fric = cons[j] + tf[j] - damp[j] * v;   /* _friction_total */
            const double tau_s = tm[j] + fric - self->armature[j] * (v - qd[j]) / self->fx[j].dt;
            defl_new[j] = 0.0;
            if (self->co_joint[j]) {   /* compliance.deflection at the link angle after the step */
                const Compliance *c = &self->co[j];
                play[j] = co_play(play[j], co_elastic(c, tau_s), c->half_loss);
                defl_new[j] = play[j] + co_te(c, d->qpos[j]);
            }
        }
        if (!store_list(dict, s_defl, defl_new, NULL) || !store_list(dict, s_play, play, NULL)) goto error;
    }
    Py_CLEAR(q_list);
    /* the tick that starts now: its sensor noise and Hall glitches (independent of reads) */
    tick += 1;
    PyObject *next = PyLong_FromLong(tick);
    if (next == NULL) return NULL;
    int st = PyDict_SetItem(dict, s_tick, next);
    Py_DECREF(next);
    if (st < 0) return NULL;
    if (tick % NOISE_BLOCK == 0) {
        PyObject *res = PyObject_CallMethodNoArgs(plant, s_draw_noise_block);
        if (res == NULL) return NULL;
        Py_DECREF(res);
    }
    PyObject *pending = attr(dict, s_glitch_pending);
    int glitch = pending == NULL ? 0 : PyObject_IsTrue(pending);
    if (glitch < 0) return NULL;
    if (glitch) {
        PyObject *res = PyObject_CallMethodNoArgs(plant, s_draw_glitches);
        if (res == NULL) return NULL;
        Py_DECREF(res);
    }
    Py_RETURN_TRUE;

error:
    Py_XDECREF(q_list);
    return NULL;

python:
    self->n_step_py++;
    Py_RETURN_FALSE;
}

/* -- sensor frames --------------------------------------------------------------------------------------- */

/* HallSensor.sector_bounds(q) as the new cache entry (lo, hi, code); NULL on error */
static PyObject *sector_bounds(Kernel *self, int j, double q) {
    const double phi = self->phase[j];
    double u = q * self->inv_res[j] + 0.5;
    if (phi != 0.0) u = u - phi;   /* HallSensor.phase_offset */
    if (!(fabs(u) < 4503599627370496.0)) {   /* beyond 2^52, or NaN: the Python method (exact, or raises) */
        PyObject *qo = PyFloat_FromDouble(q);
        if (qo == NULL) return NULL;
        PyObject *t = PyObject_CallOneArg(self->sector_bounds[j], qo);
        Py_DECREF(qo);
        return t;
    }
    const long e = self->edges[j];
    const double *errs = self->errs[j];
    /* HallSensor.sector_index */
    const double fl = floor(u);
    long n = (long)fl;
    const double frac = u - fl;
    long m = floor_mod(n, e);
    if (frac < errs[m])
        n -= 1;
    else if (frac >= 1.0 + errs[(m + 1) % e])
        n += 1;
    /* HallSensor.sector_bounds */
    const double res = self->hres[j];
    m = floor_mod(n, e);
    double lo, hi;
    if (phi != 0.0) {
        lo = ((double)n - 0.5 + errs[m] + phi) * res;
        hi = ((double)n + 0.5 + errs[(m + 1) % e] + phi) * res;
    } else {
        lo = ((double)n - 0.5 + errs[m]) * res;
        hi = ((double)n + 0.5 + errs[(m + 1) % e]) * res;
    }
    PyObject *lo_o = PyFloat_FromDouble(lo), *hi_o = PyFloat_FromDouble(hi),
             *code_o = PyLong_FromLong(SECTOR_CODES[floor_mod(n, 6)]);
    PyObject *t = (lo_o && hi_o && code_o) ? PyTuple_Pack(3, lo_o, hi_o, code_o) : NULL;
    Py_XDECREF(lo_o);
    Py_XDECREF(hi_o);
    Py_XDECREF(code_o);
    return t;
}

/* the row of the plant's scaled sensor noise for this tick (_noise_scaled: a C-ordered (1024, 7)
 * float64 array, new every 1024 ticks; its buffer is held until it is replaced), NULL: not that */
static const double *noise_row(Kernel *self, PyObject *dict, long tick) {
    PyObject *noise = attr(dict, s_noise_scaled);
    if (noise == NULL) return NULL;
    if (noise != self->noise_obj) {
        if (self->noise_obj != NULL) {
            PyBuffer_Release(&self->noise_view);
            Py_CLEAR(self->noise_obj);
        }
        if (PyObject_GetBuffer(noise, &self->noise_view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
            PyErr_Clear();
            return NULL;
        }
        Py_buffer *v = &self->noise_view;
        if (v->ndim != 2 || v->shape[0] != NOISE_BLOCK || v->shape[1] != NJ || v->itemsize != 8
            || !is_native_double(v->format)) {
            PyBuffer_Release(v);
            return NULL;
        }
        Py_INCREF(noise);
        self->noise_obj = noise;
    }
    return (const double *)self->noise_view.buf + floor_mod(tick, NOISE_BLOCK) * NJ;
}

/* Kernel.sensor_frames for the plant (alive) and its __dict__ */
static PyObject *frames_impl(Kernel *self, PyObject *dict) {
    PyObject *tick_obj = attr(dict, s_tick), *frames_tick = attr(dict, s_frames_tick);
    if (tick_obj == NULL || frames_tick == NULL || !PyLong_CheckExact(tick_obj)) goto python;
    if (frames_tick == tick_obj || (PyLong_CheckExact(frames_tick)
                                    && PyObject_RichCompareBool(frames_tick, tick_obj, Py_EQ) == 1)) {
        PyObject *frames = attr(dict, s_frames);
        if (frames == NULL) goto python;
        Py_INCREF(frames);
        return frames;
    }
    PyObject *plain = attr(dict, s_plain_frames);
    if (plain == NULL || is_true(plain) != 1) goto python;   /* a Hall fault or a drift: _fault_frames */
    int overflow;
    long tick = PyLong_AsLongAndOverflow(tick_obj, &overflow);
    if (overflow || (tick == -1 && PyErr_Occurred())) {
        PyErr_Clear();
        goto python;
    }
    PyObject *i_list = attr(dict, s_i), *hall = attr(dict, s_hall_cache);
    if (!exact_list(i_list) || !exact_list(hall)) goto python;
    const double *row = noise_row(self, dict, tick);
    if (row == NULL) goto python;
    Py_INCREF(tick_obj);
    PyObject *frames = PyList_New(NJ);
    if (frames == NULL) {
        Py_DECREF(tick_obj);
        return NULL;
    }
    const mjtNum *qpos = self->d->qpos;
    double defl[NJ];   /* (T1): the Hall sensors see q + delta (ArmPlant._sensor_q) */
    if (self->co_on && !read_list(dict, s_defl, defl)) goto python_frames;
    for (int j = 0; j < NJ; j++) {
        const double qj = self->co_on ? qpos[j] + defl[j] : qpos[j];
        PyObject *entry = PyList_GET_ITEM(hall, j);
        double lo, hi;
        if (!PyTuple_CheckExact(entry) || PyTuple_GET_SIZE(entry) != 3 || !as_double(PyTuple_GET_ITEM(entry, 0), &lo)
            || !as_double(PyTuple_GET_ITEM(entry, 1), &hi))
            goto python_frames;
        if (!(lo <= qj && qj < hi)) {   /* left the sector of the last read */
            PyObject *fresh = sector_bounds(self, j, qj);
            if (fresh == NULL) goto error;
            put(hall, j, fresh);   /* the cache owns it */
            entry = fresh;
            if (!PyTuple_CheckExact(entry) || PyTuple_GET_SIZE(entry) != 3) goto python_frames;
        }
        PyObject *code_obj = PyTuple_GET_ITEM(entry, 2);
        int of;
        long code = PyLong_CheckExact(code_obj) ? PyLong_AsLongAndOverflow(code_obj, &of) : -1;
        if (!PyLong_CheckExact(code_obj) || of || code < 0 || code > 7) goto python_frames;
        double i;
        if (!as_double(PyList_GET_ITEM(i_list, j), &i)) goto python_frames;
        const double e = row[j];
        /* (C1): the ADC code, round half to even as Python's round() */
        const double x = ((i >= 0.0 ? i : -i) * self->cs_gain[j] + self->offset[j] + e) / self->lsb[j];
        if (!isfinite(x)) goto python_frames;   /* Python: round() raises */
        double rounded = round(x);
        if (fabs(x - rounded) == 0.5) rounded = 2.0 * round(x / 2.0);
        long n;
        if (rounded < 0.0)
            n = 0;
        else if (rounded > self->max_code[j])
            n = (long)self->max_code[j];
        else
            n = (long)rounded;
        PyObject *trow = PyList_GET_ITEM(self->table[j], code);
        PyObject *frame = PyList_GET_ITEM(trow, n);
        if (frame == Py_None) {   /* first reading of its kind: SensorFrame(code, n * lsb), interned */
            PyObject *cur = PyFloat_FromDouble((double)n * self->lsb[j]);
            if (cur == NULL) goto error;
            PyObject *args[2] = {code_obj, cur};
            frame = PyObject_Vectorcall(self->frame_type, args, 2, NULL);
            Py_DECREF(cur);
            if (frame == NULL) goto error;
            put(trow, (int)n, frame);   /* the table owns it ... */
        }
        Py_INCREF(frame);               /* ... and the list */
        PyList_SET_ITEM(frames, j, frame);
    }
    if (PyDict_SetItem(dict, s_frames, frames) < 0 || PyDict_SetItem(dict, s_frames_tick, tick_obj) < 0)
        goto error;
    Py_DECREF(tick_obj);
    self->n_frames++;
    return frames;

error:
    Py_DECREF(frames);
    Py_DECREF(tick_obj);
    return NULL;
python_frames:
    Py_DECREF(frames);
    Py_DECREF(tick_obj);
python:
    self->n_frames_py++;
    Py_RETURN_NONE;
}

/* the plant (a new reference) and its __dict__ (a new reference), NULL: error set */
static PyObject *owner(Kernel *self, PyObject **dict) {
    if (self->plant_ref == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "kernel: not initialised");
        return NULL;
    }
    PyObject *plant = PyWeakref_GetObject(self->plant_ref);   /* borrowed */
    if (plant == NULL) return NULL;
    if (plant == Py_None) {
        PyErr_SetString(PyExc_RuntimeError, "kernel: its plant no longer exists");
        return NULL;
    }
    if ((*dict = PyObject_GenericGetDict(plant, NULL)) == NULL) return NULL;
    if (!PyDict_CheckExact(*dict)) {
        Py_CLEAR(*dict);
        PyErr_SetString(PyExc_TypeError, "kernel: the plant's __dict__ is not a dict");
        return NULL;
    }
    Py_INCREF(plant);   /* held for the call: callbacks could drop the caller's references */
    return plant;
}

/* step(duty) -> True (the tick is done, as ArmPlant.step does it) or False (nothing touched: run
 * the Python step). */
static PyObject *Kernel_step(Kernel *self, PyObject *duty) {
    PyObject *dict, *plant = owner(self, &dict);
    if (plant == NULL) return NULL;
    PyObject *res = step_impl(self, plant, dict, duty);
    Py_DECREF(dict);
    Py_DECREF(plant);
    return res;
}

/* sensor_frames() -> the frames of the current tick (ArmPlant.sensor_frames), or None: run the
 * Python frames (faults active, or a value Python would raise on). */
static PyObject *Kernel_sensor_frames(Kernel *self, PyObject *Py_UNUSED(ignored)) {
    PyObject *dict, *plant = owner(self, &dict);
    if (plant == NULL) return NULL;
    PyObject *res = frames_impl(self, dict);
    Py_DECREF(dict);
    Py_DECREF(plant);
    return res;
}

static PyObject *Kernel_counts(Kernel *self, PyObject *Py_UNUSED(ignored)) {
    return Py_BuildValue("{sKsKsKsKsKsK}", "step", self->n_step, "step_python", self->n_step_py, "mj_step_nocontact",
                         self->n_free, "mj_step_full", self->n_full, "frames", self->n_frames, "frames_python",
                         self->n_frames_py);
}

static PyMethodDef Kernel_methods[] = {
    {"step", (PyCFunction)Kernel_step, METH_O,
     "step(duty) -> True: the tick is done; False: nothing was touched, run the Python step."},
    {"sensor_frames", (PyCFunction)Kernel_sensor_frames, METH_NOARGS,
     "sensor_frames() -> the current tick's frames, or None: run the Python frames."},
    {"counts", (PyCFunction)Kernel_counts, METH_NOARGS,
     "Ticks and frame reads done here and handed back to Python, mj_steps per model (a dict)."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "sdfc.plant._ckernel.Kernel",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "The compiled hot path of one ArmPlant (see sdfc/plant/kernel.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_traverse = (traverseproc)Kernel_traverse,
    .tp_clear = (inquiry)Kernel_clear,
    .tp_methods = Kernel_methods,
};

static PyObject *mujoco_version(PyObject *Py_UNUSED(m), PyObject *Py_UNUSED(ignored)) {
    return Py_BuildValue("(is)", mj_version(), mj_versionString());
}

static PyMethodDef module_methods[] = {
    {"mujoco_version", mujoco_version, METH_NOARGS, "(mj_version(), mj_versionString()) of the linked libmujoco."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "_ckernel", "Compiled hot path of sdfc.plant.arm.ArmPlant (see sdfc/plant/kernel.py).",
    -1, module_methods,
};

PyMODINIT_FUNC PyInit__ckernel(void) {
    if (mj_version() != mjVERSION_HEADER) {
        PyErr_Format(PyExc_ImportError, "sdfc plant kernel: built for MuJoCo %d, libmujoco is %d", mjVERSION_HEADER,
                     mj_version());
        return NULL;
    }
    if (sizeof(mjtNum) != sizeof(double)) {
        PyErr_SetString(PyExc_ImportError, "sdfc plant kernel: MuJoCo built with single precision");
        return NULL;
    }
#define INTERN(var, text) \
    if ((var = PyUnicode_InternFromString(text)) == NULL) return NULL
    INTERN(s_tick, "tick");
    INTERN(s_i, "_i");
    INTERN(s_i_avg, "_i_avg");
    INTERN(s_tau_motor, "_tau_motor");
    INTERN(s_tau_fric, "_tau_applied_friction");
    INTERN(s_faults_on, "_faults_on");
    INTERN(s_tau_ext_nonzero, "_tau_ext_nonzero");
    INTERN(s_guard_q, "_guard_q");
    INTERN(s_guard_radius, "_guard_radius");
    INTERN(s_q_geom, "_q_geom");
    INTERN(s_qd_prev, "_qd_prev");
    INTERN(s_glitch_pending, "_glitch_pending");
    INTERN(s_frames_tick, "_frames_tick");
    INTERN(s_frames, "_frames");
    INTERN(s_plain_frames, "_plain_frames");
    INTERN(s_noise_scaled, "_noise_scaled");
    INTERN(s_hall_cache, "_hall_cache");
    INTERN(s_contact_free, "_contact_free");
    INTERN(s_draw_noise_block, "_draw_noise_block");
    INTERN(s_draw_glitches, "_draw_glitches");
    INTERN(s_gear_dtemp, "_gear_dtemp_k");
    INTERN(s_lugre_z, "_lugre_z");
    INTERN(s_cable_h, "_cable_h");
    INTERN(s_tau_cable, "_tau_cable");
    INTERN(s_damping, "_damping");
    INTERN(s_defl, "_defl");
    INTERN(s_play, "_play");
#undef INTERN
    PyObject *math = PyImport_ImportModule("math");
    if (math == NULL) return NULL;
    math_dist = PyObject_GetAttrString(math, "dist");
    Py_DECREF(math);
    if (math_dist == NULL) return NULL;
    PyObject *np = PyImport_ImportModule("numpy");
    if (np != NULL) {
        PyObject *t = PyObject_GetAttrString(np, "float64");
        Py_DECREF(np);
        if (t != NULL && PyType_Check(t) && PyType_IsSubtype((PyTypeObject *)t, &PyFloat_Type)
            && ((PyTypeObject *)t)->tp_basicsize == PyFloat_Type.tp_basicsize)
            np_float64 = (PyTypeObject *)t;   /* kept for the module's lifetime */
        else
            Py_XDECREF(t);
    }
    PyErr_Clear();
    if (PyType_Ready(&KernelType) < 0) return NULL;
    PyObject *mod = PyModule_Create(&module_def);
    if (mod == NULL) return NULL;
    Py_INCREF(&KernelType);
    if (PyModule_AddObject(mod, "Kernel", (PyObject *)&KernelType) < 0) {
        Py_DECREF(&KernelType);
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
