/* The learned self-collision rows of eq. (6) from the native kernel, optionally computed
 * on a worker thread while the caller does other work (included by _native.c).
 *
 *   rows = Rows(params, ints, columns, margin, exp_floor, threaded)
 *   rows.start(q)          # begin evaluating at q (returns at once when threaded)
 *   C, d = rows.rows(q)
 *
 * C (K, n) float64 = -dGamma/dq[:, columns] (0 where columns[c] == -1), d (K,) float64 =
 * ln(max(Gamma - margin + 1, exp_floor)): the same rows as constraints.collision_rows.
 * rows(q) returns the started job's result when q is the posture start() was given (the
 * same values after the cast to the weights' dtype), and otherwise evaluates q itself.
 *
 * Why: the IK needs these rows once per iteration, and its kinematics (pinocchio, the
 * task errors) do not depend on them; a worker on the second core hides the ~5 us of
 * Gamma and gradient behind them. One worker thread serves every threaded Rows of the
 * process (two IKs used in turn must not have two threads spinning on two cores). The
 * handoff is lock-free for the caller, which never makes a system call for it: the
 * worker spins for SPIN_NS after each job, then naps NAP_NS at a time, and only after
 * NAPS naps in a row sleeps on a condition variable that start() signals. It takes only
 * jobs posted while it was awake (one just woken from a nap runs slowly and would make
 * the caller wait); the caller takes back a job not picked up and computes it itself,
 * so a job never waits on the scheduler. The GIL is held throughout (the worker needs
 * none), so calls on one object never overlap. */

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <string.h>
#include <time.h>

#define SPIN_NS 2000000 /* 2 ms: longer than an IK iteration, short next to a time slice */
#define NAP_NS 1000000  /* 1 ms naps, NAPS of them (~0.2 s) before a deep sleep */
#define NAPS 200
enum { IDLE, PENDING, RUNNING, DONE };

typedef struct {
    PyObject_HEAD
    PyArrayObject *params;
    int64_t *ints; /* a copy, checked once (checked_copy) */
    int type, threaded;
    int64_t K, J, n;
    int64_t *columns;
    double margin, exp_floor, min_gamma; /* min_gamma: of the last posture evaluated */
    void *q, *gamma, *grad; /* the job: q, Gamma and gradient in the weights' dtype */
    double *C, *d;
    int status, has_job, registered;
    long worker_jobs; /* jobs the worker computed (written by it before DONE) */
    atomic_int state;
    atomic_long ticket; /* the job's place in the worker's postings */
} RowsObject;

/* The shared worker: the threaded objects it serves (under worker_lock), the number of
 * jobs posted so far, and its sleep. */
#define MAX_SERVED 256
static RowsObject *served[MAX_SERVED];
static int n_served = 0;
static pthread_mutex_t worker_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t worker_wake = PTHREAD_COND_INITIALIZER;
static atomic_long posted = 0;
static atomic_int worker_sleeping = 0, worker_running = 0;

/* fork() copies no threads: the child starts its own worker when it needs one, and a
 * job the parent's worker was running is pending again (its q is intact). */
static void on_fork_child(void) {
    pthread_mutex_init(&worker_lock, NULL);
    pthread_cond_init(&worker_wake, NULL);
    atomic_store(&worker_running, 0);
    atomic_store(&worker_sleeping, 0);
    for (int i = 0; i < n_served; i++) {
        int expected = RUNNING;
        atomic_compare_exchange_strong(&served[i]->state, &expected, PENDING);
    }
}

static void cpu_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

static int64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

/* Gamma, gradient and rows of the job's q, into the object's buffers (no Python calls). */
static void rows_compute(RowsObject *r) {
    const int64_t K = r->K, J = r->J, n = r->n;
    const size_t size = r->type == NPY_FLOAT32 ? sizeof(float) : sizeof(double);
    memset(r->grad, 0, (size_t)(K * J) * size);
    if (r->type == NPY_FLOAT32)
        r->status = gamma_checked_once_f32(r->q, PyArray_DATA(r->params), r->ints, r->gamma,
                                           r->grad, 1);
    else
        r->status = gamma_checked_once_f64(r->q, PyArray_DATA(r->params), r->ints, r->gamma,
                                           r->grad, 1);
    if (r->status != 1) return;
    r->min_gamma = INFINITY;
    for (int64_t i = 0; i < K; i++) {
        double g;
        if (r->type == NPY_FLOAT32) g = ((float *)r->gamma)[i];
        else g = ((double *)r->gamma)[i];
        r->min_gamma = fmin(r->min_gamma, g);
        r->d[i] = log(fmax(g - r->margin + 1.0, r->exp_floor));
        for (int64_t c = 0; c < n; c++) {
            const int64_t j = r->columns[c];
            double v = 0.0;
            if (j >= 0)
                v = r->type == NPY_FLOAT32 ? -(double)((float *)r->grad)[i * J + j]
                                           : -((double *)r->grad)[i * J + j];
            r->C[i * n + c] = v;
        }
    }
}

static void *rows_worker(void *arg) {
    (void)arg;
    long fresh = atomic_load(&posted); /* jobs posted before the worker was awake */
    long scanned = fresh;
    int64_t since = now_ns();
    int spins = 0, naps = 0;
    for (;;) {
        const long now_posted = atomic_load(&posted);
        if (now_posted != scanned) {
            RowsObject *job = NULL;
            pthread_mutex_lock(&worker_lock); /* an object leaves only under the lock */
            for (int i = 0; i < n_served && job == NULL; i++) {
                RowsObject *r = served[i];
                int expected = PENDING; /* the caller may have taken the job back */
                if (atomic_load(&r->ticket) > fresh &&
                    atomic_compare_exchange_strong(&r->state, &expected, RUNNING))
                    job = r;
            }
            pthread_mutex_unlock(&worker_lock);
            if (job != NULL) { /* RUNNING: its owner waits for DONE before freeing it */
                rows_compute(job);
                job->worker_jobs++;
                atomic_store(&job->state, DONE);
                since = now_ns();
                naps = 0;
                continue; /* another object may have a job too */
            }
            scanned = now_posted;
        }
        cpu_relax();
        if (++spins % 64 || now_ns() - since < SPIN_NS) continue;
        if (naps < NAPS) {
            struct timespec t = {0, NAP_NS};
            nanosleep(&t, NULL);
            naps++;
        } else {
            pthread_mutex_lock(&worker_lock);
            atomic_store(&worker_sleeping, 1);
            while (atomic_load(&posted) == scanned)
                pthread_cond_wait(&worker_wake, &worker_lock);
            atomic_store(&worker_sleeping, 0);
            pthread_mutex_unlock(&worker_lock);
            naps = 0;
        }
        fresh = scanned = atomic_load(&posted); /* awake again: leave what is pending */
        since = now_ns();
    }
    return NULL;
}

/* Serve r from the shared worker, starting it on first use; 0 when that cannot be (the
 * object then computes every job itself). */
static int rows_serve(RowsObject *r) {
    if (r->registered && atomic_load(&worker_running)) return 1;
    pthread_mutex_lock(&worker_lock);
    int ok = 1;
    if (!r->registered) {
        if (n_served < MAX_SERVED) {
            served[n_served++] = r;
            r->registered = 1;
        } else {
            ok = 0;
        }
    }
    if (ok && !atomic_load(&worker_running)) {
        pthread_t thread;
        pthread_attr_t attr;
        pthread_attr_init(&attr);
        pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
        if (pthread_create(&thread, &attr, rows_worker, NULL) == 0)
            atomic_store(&worker_running, 1);
        else
            ok = 0;
        pthread_attr_destroy(&attr);
    }
    pthread_mutex_unlock(&worker_lock);
    if (!ok) r->threaded = 0;
    return ok;
}

static void rows_dealloc(RowsObject *r) {
    if (r->registered) {
        pthread_mutex_lock(&worker_lock);
        for (int i = 0; i < n_served; i++)
            if (served[i] == r) {
                served[i] = served[--n_served];
                break;
            }
        pthread_mutex_unlock(&worker_lock);
        while (atomic_load(&r->state) == RUNNING) cpu_relax(); /* the worker's last job */
    }
    Py_XDECREF(r->params);
    PyMem_Free(r->ints);
    PyMem_Free(r->columns);
    PyMem_Free(r->q);
    PyMem_Free(r->gamma);
    PyMem_Free(r->grad);
    PyMem_Free(r->C);
    PyMem_Free(r->d);
    Py_TYPE(r)->tp_free((PyObject *)r);
}

static int rows_init(RowsObject *r, PyObject *args, PyObject *kwargs) {
    static char *names[] = {"params", "ints", "columns", "margin", "exp_floor", "threaded",
                            NULL};
    PyObject *params, *ints, *columns_obj;
    double margin, exp_floor;
    int threaded;
    if (r->params != NULL) {
        PyErr_SetString(PyExc_TypeError, "Rows is initialised once");
        return -1;
    }
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OOOddp", names, &params, &ints,
                                     &columns_obj, &margin, &exp_floor, &threaded))
        return -1;
    int type;
    int64_t *iv = checked_copy(params, ints, &type);
    if (iv == NULL) return -1;
    PyMem_Free(r->ints); /* a failed init before */
    r->ints = iv;        /* freed by rows_dealloc from here on */
    PyArrayObject *p = (PyArrayObject *)params;
    if (iv[5] > MAX_WIDTH) { /* start() and rows() read q into MAX_WIDTH-long buffers */
        PyErr_SetString(PyExc_ValueError, "more joints than MAX_WIDTH");
        return -1;
    }
    PyArrayObject *cols = (PyArrayObject *)PyArray_FROM_OTF(
        columns_obj, NPY_INT64, NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
    if (cols == NULL) return -1;
    if (PyArray_NDIM(cols) != 1) {
        Py_DECREF(cols);
        PyErr_SetString(PyExc_ValueError, "columns must be one-dimensional");
        return -1;
    }
    r->K = iv[0];
    r->J = iv[5];
    r->n = PyArray_DIM(cols, 0);
    const int64_t *cv = (const int64_t *)PyArray_DATA(cols);
    for (int64_t c = 0; c < r->n; c++)
        if (cv[c] < -1 || cv[c] >= r->J) {
            Py_DECREF(cols);
            PyErr_Format(PyExc_ValueError, "columns must be joint indices below %lld or -1",
                         (long long)r->J);
            return -1;
        }
    const size_t size = type == NPY_FLOAT32 ? sizeof(float) : sizeof(double);
    r->columns = PyMem_Malloc((size_t)(r->n > 0 ? r->n : 1) * sizeof(int64_t));
    r->q = PyMem_Malloc((size_t)r->J * size);
    r->gamma = PyMem_Malloc((size_t)r->K * size);
    r->grad = PyMem_Malloc((size_t)(r->K * r->J) * size);
    r->C = PyMem_Malloc((size_t)(r->K * (r->n > 0 ? r->n : 1)) * sizeof(double));
    r->d = PyMem_Malloc((size_t)r->K * sizeof(double));
    if (!r->columns || !r->q || !r->gamma || !r->grad || !r->C || !r->d) {
        Py_DECREF(cols);
        PyErr_NoMemory();
        return -1;
    }
    memcpy(r->columns, cv, (size_t)r->n * sizeof(int64_t));
    Py_DECREF(cols);
    Py_INCREF(params);
    r->params = p;
    r->type = type;
    r->margin = margin;
    r->exp_floor = exp_floor;
    r->min_gamma = NAN;
    r->threaded = threaded;
    atomic_store(&r->state, IDLE);
    return 0;
}

/* q as J values of the weights' dtype into dst: straight from a 1-D float64 or float32
 * array (the IK's joints, a strided view), otherwise through numpy's conversion. 0 with
 * an exception set when q is not (J,). */
static int rows_load(RowsObject *r, PyObject *obj, void *dst) {
    if (r->params == NULL) {
        PyErr_SetString(PyExc_TypeError, "Rows was not initialised");
        return 0;
    }
    PyArrayObject *q = NULL;
    if (PyArray_Check(obj)) {
        q = (PyArrayObject *)obj;
        Py_INCREF(q);
    } else {
        q = (PyArrayObject *)PyArray_FROM_OTF(obj, r->type, NPY_ARRAY_IN_ARRAY |
                                                              NPY_ARRAY_FORCECAST);
        if (q == NULL) return 0;
    }
    if (PyArray_NDIM(q) != 1 || PyArray_DIM(q, 0) != r->J) {
        Py_DECREF(q);
        PyErr_Format(PyExc_ValueError, "q must have shape (%lld,) in radians",
                     (long long)r->J);
        return 0;
    }
    const int type = PyArray_TYPE(q);
    if (type != NPY_FLOAT64 && type != NPY_FLOAT32) { /* other dtypes: numpy casts */
        PyArrayObject *cast = (PyArrayObject *)PyArray_FROM_OTF(
            (PyObject *)q, r->type, NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
        Py_DECREF(q);
        if (cast == NULL) return 0;
        q = cast;
    }
    const char *src = PyArray_DATA(q);
    const npy_intp stride = PyArray_STRIDE(q, 0);
    const int from64 = PyArray_TYPE(q) == NPY_FLOAT64;
    for (int64_t j = 0; j < r->J; j++) {
        const double v = from64 ? *(const double *)(src + j * stride)
                                : (double)*(const float *)(src + j * stride);
        if (r->type == NPY_FLOAT32) ((float *)dst)[j] = (float)v;
        else ((double *)dst)[j] = v;
    }
    Py_DECREF(q);
    return 1;
}

/* Wait for a job the worker is running, or take back one it has not picked up. */
static void rows_settle(RowsObject *r, int compute) {
    int expected = PENDING;
    if (atomic_compare_exchange_strong(&r->state, &expected, compute ? RUNNING : IDLE)) {
        if (compute) {
            rows_compute(r);
            atomic_store(&r->state, DONE);
        }
        return;
    }
    int spins = 0;
    while (atomic_load(&r->state) == RUNNING)
        if (++spins % 1024) cpu_relax();
        else sched_yield();
}

static PyObject *rows_start(RowsObject *r, PyObject *obj) {
    double q[MAX_WIDTH]; /* J values of either dtype; J <= MAX_WIDTH (rows_init) */
    if (!rows_load(r, obj, q)) return NULL;
    rows_settle(r, 0); /* drop an unused job; the buffers are a running one's until done */
    const size_t size = r->type == NPY_FLOAT32 ? sizeof(float) : sizeof(double);
    memcpy(r->q, q, (size_t)r->J * size);
    r->has_job = 1;
    if (r->threaded && rows_serve(r)) {
        /* pending with its ticket before the count moves: a worker that sees the count
         * move finds the job (the GIL orders the posts) */
        atomic_store(&r->ticket, atomic_load(&posted) + 1);
        atomic_store(&r->state, PENDING);
        atomic_fetch_add(&posted, 1);
        if (atomic_load(&worker_sleeping)) {
            pthread_mutex_lock(&worker_lock);
            pthread_cond_signal(&worker_wake);
            pthread_mutex_unlock(&worker_lock);
        }
    } else {
        atomic_store(&r->state, PENDING); /* computed by rows() */
    }
    Py_RETURN_NONE;
}

static PyObject *rows_rows(RowsObject *r, PyObject *obj) {
    double q[MAX_WIDTH]; /* J <= MAX_WIDTH (rows_init) */
    if (!rows_load(r, obj, q)) return NULL;
    const size_t size = r->type == NPY_FLOAT32 ? sizeof(float) : sizeof(double);
    rows_settle(r, 1);
    if (!r->has_job || memcmp(r->q, q, (size_t)r->J * size) != 0) {
        memcpy(r->q, q, (size_t)r->J * size); /* not the started posture */
        rows_compute(r);
    }
    r->has_job = 0;
    atomic_store(&r->state, IDLE);
    if (r->status != 1) {
        PyErr_SetString(PyExc_ValueError, r->status == 0 ? "q contains NaN or inf"
                                                         : BAD_PACKING);
        return NULL;
    }
    npy_intp cshape[2] = {(npy_intp)r->K, (npy_intp)r->n}, kshape[1] = {(npy_intp)r->K};
    PyArrayObject *C = (PyArrayObject *)PyArray_SimpleNew(2, cshape, NPY_FLOAT64);
    PyArrayObject *d = (PyArrayObject *)PyArray_SimpleNew(1, kshape, NPY_FLOAT64);
    if (C == NULL || d == NULL) {
        Py_XDECREF(C);
        Py_XDECREF(d);
        return NULL;
    }
    memcpy(PyArray_DATA(C), r->C, (size_t)(r->K * r->n) * sizeof(double));
    memcpy(PyArray_DATA(d), r->d, (size_t)r->K * sizeof(double));
    PyObject *out = PyTuple_Pack(2, (PyObject *)C, (PyObject *)d);
    Py_DECREF(C);
    Py_DECREF(d);
    return out;
}

static PyObject *rows_threaded(RowsObject *r, void *closure) {
    (void)closure;
    return PyBool_FromLong(r->threaded);
}

static PyMethodDef rows_methods[] = {
    {"start", (PyCFunction)rows_start, METH_O,
     "start(q): begin evaluating the rows at q (on the worker thread when threaded)"},
    {"rows", (PyCFunction)rows_rows, METH_O,
     "rows(q) -> (C (K, n), d (K,)): the rows at q; the started job's "
     "result when q is the started posture"},
    {NULL, NULL, 0, NULL}};

static PyObject *rows_worker_jobs(RowsObject *r, void *closure) {
    (void)closure;
    while (atomic_load(&r->state) == RUNNING) cpu_relax(); /* it counts before DONE */
    return PyLong_FromLong(r->worker_jobs);
}

static PyObject *rows_min_gamma(RowsObject *r, void *closure) {
    (void)closure;
    return PyFloat_FromDouble(r->min_gamma);
}

static PyObject *rows_gamma(RowsObject *r, void *closure) {
    (void)closure;
    npy_intp shape[1] = {(npy_intp)r->K};
    PyArrayObject *g = (PyArrayObject *)PyArray_SimpleNew(1, shape, NPY_FLOAT64);
    if (g == NULL) return NULL;
    double *out = (double *)PyArray_DATA(g);
    for (int64_t i = 0; i < r->K; i++)
        out[i] = isnan(r->min_gamma) ? NAN
                 : r->type == NPY_FLOAT32 ? (double)((float *)r->gamma)[i]
                                          : ((double *)r->gamma)[i];
    return (PyObject *)g;
}

static PyGetSetDef rows_getset[] = {
    {"threaded", (getter)rows_threaded, NULL, "whether jobs run on the worker thread", NULL},
    {"worker_jobs", (getter)rows_worker_jobs, NULL,
     "how many started jobs the worker thread computed", NULL},
    {"min_gamma", (getter)rows_min_gamma, NULL,
     "the smallest Gamma of the posture the last rows() returned (NaN before any)", NULL},
    {"gamma", (getter)rows_gamma, NULL,
     "Gamma (K,) float64 of the posture the last rows() returned (NaN before any)", NULL},
    {NULL, NULL, NULL, NULL, NULL}};

static PyTypeObject RowsType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "sca_gym.boundary._native.Rows",
    .tp_basicsize = sizeof(RowsObject),
    .tp_dealloc = (destructor)rows_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Rows(params, ints, columns, margin, exp_floor, threaded): the learned "
              "self-collision rows C dq <= d at a posture, optionally on a worker thread",
    .tp_methods = rows_methods,
    .tp_getset = rows_getset,
    .tp_init = (initproc)rows_init,
    .tp_new = PyType_GenericNew,
};
