/* atcsim._wire: the client's hot path for packed replies, compiled.

   A single-env step's round trip from Python was mostly the client's own interpreter work after
   the reply arrived: parsing the Response with protobuf, making the record and its field views,
   and the bookkeeping around them, each step with cold caches because the thread slept through
   the wait (docs/benchmarks.md, "Where the single env stands"). PackedReply does that work in
   one call: it reads the protobuf wire format of the common reply directly (this request's id,
   an OK status, a step or reset Batch whose tensors are one packed blob in the message) and
   returns the arrays viewing one copy of the blob, and the episode metrics as metrics_to_dict
   makes them.
   Everything else, such as an error, another request's reply, a blob in a frame or a
   shared-memory slot, or bytes it cannot read, it declines (returns None) without consuming
   anything, and the caller decodes the reply with protobuf as before. So this module decides
   nothing the pure-Python path does not, and the client works without it. A PackedReply made
   with batch= returns the Batch itself, the whole-pool step's Python call fewer. splice writes
   the step request the same way, in one call from the actions array, which with shape= it also
   checks. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <stdint.h>
#include <string.h>

enum { kMaxFields = 8, kMaxDims = 4, kMaxEpisodes = 256 };

/* Field numbers of atcsim.v1 (proto/atcsim/v1/atcsim.proto). */
enum {
  kResponseRequestId = 1,
  kResponseStatus = 2,
  kResponseReset = 12,
  kResponseStep = 13,
  kStatusCode = 1,
  kTensorShape = 2,
  kMetricsActionsPerAircraft = 6,
  kBatchEnvIds = 1,
  kBatchEpisodes = 8,
  kBatchPacked = 11,
  kBatchSharedSlot = 12,
};

enum { kVarint = 0, kFixed64 = 1, kLengthDelimited = 2, kFixed32 = 5 };

typedef struct {
  Py_ssize_t offset;
  PyArray_Descr* dtype;
  int ndim;
  npy_intp dims[kMaxDims];
} Field;

typedef struct {
  PyObject_HEAD Py_ssize_t size;
  int num_fields;
  Field fields[kMaxFields];
  /* With batch=: the class each reply becomes, the attribute of each array and then of the
     episodes (a tuple of num_fields + 1 names), and (name, value) pairs every one gets. */
  PyTypeObject* batch_type;
  PyObject* batch_names;
  PyObject* batch_constants;
} PackedReply;

/* Reads a base-128 varint at *p (below end); 0 where it is truncated or over 10 bytes. */
static int ReadVarint(const uint8_t** p, const uint8_t* end, uint64_t* value) {
  uint64_t v = 0;
  for (int shift = 0; shift < 70 && *p < end; shift += 7) {
    const uint8_t byte = *(*p)++;
    v |= (uint64_t)(byte & 0x7F) << shift;
    if (!(byte & 0x80)) {
      *value = v;
      return 1;
    }
  }
  return 0;
}

/* Reads one field's tag and, for a length-delimited one, its bounds; skips a scalar. Returns the
   field number (0 where the bytes are malformed or use groups, which atcsim.v1 never does). */
static uint64_t NextField(const uint8_t** p, const uint8_t* end, int* wire_type, uint64_t* varint,
                          const uint8_t** data, uint64_t* length) {
  uint64_t tag;
  if (!ReadVarint(p, end, &tag)) return 0;
  *wire_type = (int)(tag & 7);
  switch (*wire_type) {
    case kVarint:
      if (!ReadVarint(p, end, varint)) return 0;
      break;
    case kFixed64:
      if (end - *p < 8) return 0;
      *data = *p;
      *p += 8;
      break;
    case kFixed32:
      if (end - *p < 4) return 0;
      *data = *p;
      *p += 4;
      break;
    case kLengthDelimited:
      if (!ReadVarint(p, end, length) || *length > (uint64_t)(end - *p)) return 0;
      *data = *p;
      *p += *length;
      break;
    default:
      return 0;
  }
  return tag >> 3 <= 0x1FFFFFFF ? tag >> 3 : 0; /* protobuf's largest field number */
}

/* Whether p..end is a packed run of varints. */
static int PackedVarints(const uint8_t* p, const uint8_t* end) {
  uint64_t value;
  while (p < end) {
    if (!ReadVarint(&p, end, &value)) return 0;
  }
  return 1;
}

/* Whether p..end parses as fields, a packed repeated varint field `packed` among them (0: none),
   and so as any message of atcsim.v1 whose other fields are scalars and bytes, such as a Tensor:
   the bytes the protobuf path would also refuse, this module must not read as arrays. */
static int WellFormed(const uint8_t* p, const uint8_t* end, uint64_t packed) {
  while (p < end) {
    int wire_type;
    uint64_t varint, length = 0;
    const uint8_t* data = NULL;
    const uint64_t field = NextField(&p, end, &wire_type, &varint, &data, &length);
    if (field == 0) return 0;
    if (field == packed && wire_type == kLengthDelimited && !PackedVarints(data, data + length)) {
      return 0;
    }
  }
  return 1;
}

/* Where a Batch's episode metrics lie. */
typedef struct {
  int count;
  const uint8_t* begin[kMaxEpisodes];
  const uint8_t* end[kMaxEpisodes];
} Episodes;

/* The packed blob of a Batch, with its episode metrics in *episodes; NULL where the batch has
   what only the protobuf path handles (a shared-memory slot, more than kMaxEpisodes episodes)
   or is malformed. Its Tensors are checked only for being well formed: in a packed batch the
   layout, not they, says where each array lies. */
static const uint8_t* PackedBlob(const uint8_t* p, const uint8_t* end, uint64_t* size,
                                 Episodes* episodes) {
  const uint8_t* blob = NULL;
  episodes->count = 0;
  while (p < end) {
    int wire_type;
    uint64_t varint, length = 0;
    const uint8_t* data = NULL;
    const uint64_t field = NextField(&p, end, &wire_type, &varint, &data, &length);
    if (field == 0 || field == kBatchSharedSlot) return NULL;
    if (wire_type != kLengthDelimited) {
      if (field == kBatchEpisodes) return NULL; /* unknown to protobuf: keep to its path */
      continue;                                 /* protobuf keeps it as an unknown field */
    }
    if (field == kBatchPacked) {
      blob = data;
      *size = length;
    } else if (field == kBatchEnvIds) {
      if (!PackedVarints(data, data + length)) return NULL;
    } else if ((field >= 2 && field <= 7) || field == 9 || field == 10) { /* Tensors */
      if (!WellFormed(data, data + length, kTensorShape)) return NULL;
    } else if (field == kBatchEpisodes) {
      if (episodes->count == kMaxEpisodes ||
          !WellFormed(data, data + length, kMetricsActionsPerAircraft)) {
        return NULL;
      }
      episodes->begin[episodes->count] = data;
      episodes->end[episodes->count++] = data + length;
    }
  }
  return blob;
}

/* The keys of an episode's dict, in metrics_to_dict's order, by EpisodeMetrics field number
   (1-13); made at import. */
static PyObject* metric_keys[14];
static const char* const kMetricNames[14] = {NULL,
                                             "env_id",
                                             "seed",
                                             "num_aircraft",
                                             "intrusions",
                                             "actions",
                                             "actions_per_aircraft",
                                             "distance_overhead",
                                             "steps",
                                             "aircraft_exited",
                                             "episode_return",
                                             "terminated",
                                             "truncated",
                                             "closed_by_autoreset"};

/* Appends an int32 field's value (the low 32 bits of its varint, as protobuf reads it). */
static int AppendInt32(PyObject* list, uint64_t varint) {
  PyObject* item = PyLong_FromLong((int32_t)(uint32_t)varint);
  if (item == NULL) return -1;
  const int result = PyList_Append(list, item);
  Py_DECREF(item);
  return result;
}

/* One EpisodeMetrics (already checked well formed) as metrics_to_dict makes it: protobuf's
   values for each field type, the last occurrence of a scalar winning, a field of another wire
   type ignored as protobuf ignores it, and the repeated field packed or not. */
static PyObject* EpisodeDict(const uint8_t* p, const uint8_t* end) {
  uint64_t values[14] = {0};
  double doubles[14] = {0};
  PyObject* per_aircraft = PyList_New(0);
  if (per_aircraft == NULL) return NULL;
  while (p < end) {
    int wire_type;
    uint64_t varint = 0, length = 0;
    const uint8_t* data = NULL;
    const uint64_t field = NextField(&p, end, &wire_type, &varint, &data, &length);
    if (field == kMetricsActionsPerAircraft && wire_type == kVarint) {
      if (AppendInt32(per_aircraft, varint) < 0) {
        Py_DECREF(per_aircraft);
        return NULL;
      }
    } else if (field == kMetricsActionsPerAircraft && wire_type == kLengthDelimited) {
      uint64_t v;
      for (const uint8_t* q = data; q < data + length && ReadVarint(&q, data + length, &v);) {
        if (AppendInt32(per_aircraft, v) < 0) {
          Py_DECREF(per_aircraft);
          return NULL;
        }
      }
    } else if (field == 7 || field == 10) {
      if (wire_type == kFixed64) memcpy(&doubles[field], data, 8);
    } else if (field >= 1 && field <= 13 && wire_type == kVarint) {
      values[field] = varint;
    }
  }
  PyObject* dict = PyDict_New();
  if (dict == NULL) {
    Py_DECREF(per_aircraft);
    return NULL;
  }
  for (int f = 1; f <= 13; ++f) {
    PyObject* value;
    switch (f) {
      case 1: /* uint32 */
        value = PyLong_FromUnsignedLong((uint32_t)values[f]);
        break;
      case 2: /* uint64 */
        value = PyLong_FromUnsignedLongLong(values[f]);
        break;
      case 4:
      case 5: /* int64 */
        value = PyLong_FromLongLong((int64_t)values[f]);
        break;
      case 6:
        value = per_aircraft;
        Py_INCREF(value);
        break;
      case 7:
      case 10:
        value = PyFloat_FromDouble(doubles[f]);
        break;
      case 11:
      case 12:
      case 13:
        value = PyBool_FromLong(values[f] != 0);
        break;
      default: /* int32 */
        value = PyLong_FromLong((int32_t)(uint32_t)values[f]);
    }
    if (value == NULL || PyDict_SetItem(dict, metric_keys[f], value) < 0) {
      Py_XDECREF(value);
      Py_DECREF(dict);
      Py_DECREF(per_aircraft);
      return NULL;
    }
    Py_DECREF(value);
  }
  Py_DECREF(per_aircraft);
  return dict;
}

/* 0 for an OK status without text (what the server sends), 1 for any other (an error, or a
   message whose UTF-8 the protobuf path would check), -1 if malformed. */
static int64_t StatusCode(const uint8_t* p, const uint8_t* end) {
  int64_t code = 0;
  while (p < end) {
    int wire_type;
    uint64_t varint = 0, length = 0;
    const uint8_t* data;
    const uint64_t field = NextField(&p, end, &wire_type, &varint, &data, &length);
    if (field == 0) return -1;
    if (field == kStatusCode && wire_type == kVarint && varint != 0) code = 1;
    if (wire_type == kLengthDelimited && length > 0) code = 1;
  }
  return code;
}

static void PackedReply_dealloc(PackedReply* self) {
  for (int i = 0; i < self->num_fields; ++i) Py_XDECREF(self->fields[i].dtype);
  Py_XDECREF(self->batch_type);
  Py_XDECREF(self->batch_names);
  Py_XDECREF(self->batch_constants);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

/* Checks and keeps batch=(cls, names, constants); 0 with an exception where it is not one. */
static int SetBatch(PackedReply* self, PyObject* batch) {
  Py_CLEAR(self->batch_type);
  Py_CLEAR(self->batch_names);
  Py_CLEAR(self->batch_constants);
  if (batch == NULL || batch == Py_None) return 1;
  PyObject *cls, *names, *constants;
  if (!PyArg_ParseTuple(batch, "O!O!O!:batch", &PyType_Type, &cls, &PyTuple_Type, &names,
                        &PyTuple_Type, &constants)) {
    return 0;
  }
  /* Made as pickle makes an instance: the class's own object.__new__, then each attribute. A
     class with a __new__ of its own would be bypassed, so it is refused. */
  if (((PyTypeObject*)cls)->tp_new != PyBaseObject_Type.tp_new) {
    PyErr_SetString(PyExc_ValueError, "batch: the class must not define __new__");
    return 0;
  }
  if (PyTuple_GET_SIZE(names) != self->num_fields + 1) {
    PyErr_Format(PyExc_ValueError, "batch: %d names (one per field, then the episodes), not %zd",
                 self->num_fields + 1, PyTuple_GET_SIZE(names));
    return 0;
  }
  for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(names); ++i) {
    if (!PyUnicode_Check(PyTuple_GET_ITEM(names, i))) {
      PyErr_SetString(PyExc_TypeError, "batch: the names must be strings");
      return 0;
    }
  }
  for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(constants); ++i) {
    PyObject* pair = PyTuple_GET_ITEM(constants, i);
    if (!PyTuple_Check(pair) || PyTuple_GET_SIZE(pair) != 2 ||
        !PyUnicode_Check(PyTuple_GET_ITEM(pair, 0))) {
      PyErr_SetString(PyExc_TypeError, "batch: the constants must be (name, value) pairs");
      return 0;
    }
  }
  Py_INCREF(cls);
  Py_INCREF(names);
  Py_INCREF(constants);
  self->batch_type = (PyTypeObject*)cls;
  self->batch_names = names;
  self->batch_constants = constants;
  return 1;
}

/* The batch= instance holding the items of `values` (the arrays, then the episodes; the tuple
   is a new reference, consumed here) and the constants; NULL with an exception on failure. */
static PyObject* MakeBatch(PackedReply* self, PyObject* values) {
  PyObject* batch = self->batch_type->tp_alloc(self->batch_type, 0);
  for (Py_ssize_t i = 0; batch != NULL && i < PyTuple_GET_SIZE(self->batch_names); ++i) {
    if (PyObject_SetAttr(batch, PyTuple_GET_ITEM(self->batch_names, i),
                         PyTuple_GET_ITEM(values, i)) < 0) {
      Py_CLEAR(batch);
    }
  }
  for (Py_ssize_t i = 0; batch != NULL && i < PyTuple_GET_SIZE(self->batch_constants); ++i) {
    PyObject* pair = PyTuple_GET_ITEM(self->batch_constants, i);
    if (PyObject_SetAttr(batch, PyTuple_GET_ITEM(pair, 0), PyTuple_GET_ITEM(pair, 1)) < 0) {
      Py_CLEAR(batch);
    }
  }
  Py_DECREF(values);
  return batch;
}

static int PackedReply_init(PackedReply* self, PyObject* args, PyObject* kwargs) {
  static char* keywords[] = {"size", "fields", "batch", NULL};
  Py_ssize_t size;
  PyObject *fields, *batch = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kwargs, "nO|$O:PackedReply", keywords, &size, &fields,
                                   &batch)) {
    return -1;
  }
  PyObject* sequence = PySequence_Fast(fields, "fields: a sequence of (offset, dtype, shape)");
  if (sequence == NULL) return -1;
  const Py_ssize_t count = PySequence_Fast_GET_SIZE(sequence);
  if (count < 1 || count > kMaxFields) {
    PyErr_Format(PyExc_ValueError, "fields: 1 to %d of them, not %zd", kMaxFields, count);
    Py_DECREF(sequence);
    return -1;
  }
  for (int i = 0; i < self->num_fields; ++i) Py_CLEAR(self->fields[i].dtype);
  self->num_fields = 0;
  self->size = size;
  for (Py_ssize_t i = 0; i < count; ++i) {
    Field* f = &self->fields[i];
    PyObject* shape;
    PyArray_Descr* dtype = NULL;
    if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(sequence, i), "nO&O:a field", &f->offset,
                          PyArray_DescrConverter, &dtype, &shape)) {
      Py_DECREF(sequence);
      return -1;
    }
    f->dtype = dtype; /* owned from here: the dealloc and a later init release it */
    self->num_fields = (int)i + 1;
    PyArray_Dims dims = {NULL, 0};
    if (!PyArray_IntpConverter(shape, &dims)) {
      Py_DECREF(sequence);
      return -1;
    }
    npy_intp bytes = PyDataType_ELSIZE(dtype);
    int ok = dims.len <= kMaxDims;
    for (int d = 0; ok && d < dims.len; ++d) {
      ok = dims.ptr[d] >= 0;
      f->dims[d] = dims.ptr[d];
      bytes *= dims.ptr[d];
    }
    f->ndim = dims.len;
    PyDimMem_FREE(dims.ptr);
    if (!ok || f->offset < 0 || bytes > size - f->offset || PyDataType_HASFIELDS(dtype) ||
        PyDataType_HASSUBARRAY(dtype) || PyDataType_REFCHK(dtype)) {
      PyErr_Format(PyExc_ValueError,
                   "field %zd: a plain dtype and up to %d non-negative dims that fit in the %zd "
                   "byte blob from offset %zd",
                   i, kMaxDims, size, f->offset);
      Py_DECREF(sequence);
      return -1;
    }
  }
  Py_DECREF(sequence);
  return SetBatch(self, batch) ? 0 : -1;
}

/* The arrays and the episodes of a reply that PackedReply takes whole, as a tuple (or as the
   batch= class); None otherwise. */
static PyObject* PackedReply_call(PackedReply* self, PyObject* args, PyObject* kwargs) {
  PyObject* message;
  unsigned long long request_id;
  if (kwargs != NULL && PyDict_GET_SIZE(kwargs) > 0) {
    PyErr_SetString(PyExc_TypeError, "PackedReply(message, request_id) takes no keywords");
    return NULL;
  }
  if (!PyArg_ParseTuple(args, "OK:PackedReply", &message, &request_id)) return NULL;
  Py_buffer view;
  if (PyObject_GetBuffer(message, &view, PyBUF_SIMPLE) < 0) return NULL;
  const uint8_t *p = (const uint8_t*)view.buf, *end = p + view.len;
  uint64_t id = 0, blob_size = 0;
  const uint8_t *blob = NULL, *batch = NULL, *batch_end = NULL;
  int ok = 1;
  while (ok && p < end) {
    int wire_type;
    uint64_t varint = 0, length = 0;
    const uint8_t* data = NULL;
    const uint64_t field = NextField(&p, end, &wire_type, &varint, &data, &length);
    if (field == kResponseRequestId && wire_type == kVarint) {
      id = varint; /* the last occurrence wins, as in protobuf */
    } else if (field == kResponseStatus && wire_type == kLengthDelimited) {
      const int64_t status = StatusCode(data, data + length);
      if (status != 0) ok = 0; /* an error or malformed; repeated statuses merge */
    } else if ((field == kResponseStep || field == kResponseReset) &&
               wire_type == kLengthDelimited && batch == NULL) {
      batch = data;
      batch_end = data + length;
    } else if (field == 0 || (field >= 10 && field <= 15) || field == kResponseRequestId ||
               field == kResponseStatus) {
      /* Malformed, another body or a second one (protobuf would merge or replace), or a known
         field of another wire type. */
      ok = 0;
    }
  }
  Episodes episodes;
  if (ok && batch != NULL && id == request_id) {
    blob = PackedBlob(batch, batch_end, &blob_size, &episodes);
  }
  if (blob == NULL || blob_size != (uint64_t)self->size) {
    PyBuffer_Release(&view);
    Py_RETURN_NONE;
  }
  /* One copy, which every array views: its data is 16-byte aligned, so the layout's fields are
     aligned, and the reply's frame goes as soon as the caller drops it. */
  PyObject* owner = PyBytes_FromStringAndSize((const char*)blob, (Py_ssize_t)blob_size);
  PyObject* metrics = owner == NULL ? NULL : PyList_New(episodes.count);
  for (int e = 0; metrics != NULL && e < episodes.count; ++e) {
    PyObject* dict = EpisodeDict(episodes.begin[e], episodes.end[e]);
    if (dict == NULL)
      Py_CLEAR(metrics);
    else
      PyList_SET_ITEM(metrics, e, dict);
  }
  PyBuffer_Release(&view); /* the episodes read it */
  PyObject* out = metrics == NULL ? NULL : PyTuple_New(self->num_fields + 1);
  if (out == NULL) {
    Py_XDECREF(metrics);
    Py_XDECREF(owner);
    return NULL;
  }
  PyTuple_SET_ITEM(out, self->num_fields, metrics);
  char* base = PyBytes_AS_STRING(owner);
  for (int i = 0; i < self->num_fields; ++i) {
    const Field* f = &self->fields[i];
    Py_INCREF(f->dtype); /* stolen by the constructor */
    PyObject* array = PyArray_NewFromDescr(&PyArray_Type, f->dtype, f->ndim, (npy_intp*)f->dims,
                                           NULL, base + f->offset, 0 /* read-only */, NULL);
    if (array == NULL) {
      Py_DECREF(out);
      Py_DECREF(owner);
      return NULL;
    }
    Py_INCREF(owner);
    if (PyArray_SetBaseObject((PyArrayObject*)array, owner) < 0) { /* steals owner */
      Py_DECREF(array);
      Py_DECREF(out);
      Py_DECREF(owner);
      return NULL;
    }
    PyTuple_SET_ITEM(out, i, array);
  }
  Py_DECREF(owner);
  return self->batch_type == NULL ? out : MakeBatch(self, out);
}

static PyTypeObject PackedReplyType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "atcsim._wire.PackedReply",
    .tp_doc = PyDoc_STR(
        "PackedReply(size, fields): decodes the packed replies of one batch shape. fields: "
        "(offset, dtype, shape) of each array in the size-byte blob. Called with a reply's bytes "
        "(any buffer) and the request id it must answer, it returns the arrays, read-only views "
        "of one copy of the blob, followed by the list of the episode metrics dicts; or None for "
        "a reply it leaves to protobuf: another request's, an error, one with a shared-memory "
        "slot, a blob of another size, or bytes it cannot read. With batch=(cls, names, "
        "constants) it returns an instance of cls instead, made as pickle makes one (its "
        "object.__new__, then each attribute): names[i] set to the i-th array and the last "
        "name to the episodes, and each (name, value) of constants set as well."),
    .tp_basicsize = sizeof(PackedReply),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)PackedReply_init,
    .tp_dealloc = (destructor)PackedReply_dealloc,
    .tp_call = (ternaryfunc)PackedReply_call,
};

/* Whether `object` is an ndarray (not a subclass) of native float32, C-contiguous, of `shape`
   (a tuple of ints). */
static int IsActionsArray(PyObject* object, PyObject* shape) {
  if (!PyArray_CheckExact(object) || !PyTuple_Check(shape)) return 0;
  PyArrayObject* array = (PyArrayObject*)object;
  const PyArray_Descr* dtype = PyArray_DESCR(array);
  if (dtype->type_num != NPY_FLOAT32 || !PyArray_ISNBO(dtype->byteorder) ||
      !PyArray_IS_C_CONTIGUOUS(array) || PyArray_NDIM(array) != PyTuple_GET_SIZE(shape)) {
    return 0;
  }
  for (int d = 0; d < PyArray_NDIM(array); ++d) {
    PyObject* dim = PyTuple_GET_ITEM(shape, d);
    if (!PyLong_Check(dim) || PyLong_AsSsize_t(dim) != PyArray_DIM(array, d)) {
      PyErr_Clear(); /* a dim too large to compare is no match */
      return 0;
    }
  }
  return 1;
}

/* splice(head, request_id, body, data, shape=None): head + varint(request_id) + body + data as
   one bytes object, which is StepEncoder.encode without its reply slot: a step request spliced
   in one call from any buffers, such as the actions array itself (C-contiguous). With `shape`,
   `data` must be the actions as the pool takes them on its fast path (IsActionsArray); for
   anything else it returns None, and the caller takes its general path. */
static PyObject* Splice(PyObject* module, PyObject* args) {
  (void)module;
  Py_buffer head, body, data;
  PyObject *id_object, *data_object, *shape = Py_None;
  if (!PyArg_ParseTuple(args, "y*O!y*O|O:splice", &head, &PyLong_Type, &id_object, &body,
                        &data_object, &shape)) {
    return NULL;
  }
  if (shape != Py_None && !IsActionsArray(data_object, shape)) {
    PyBuffer_Release(&head);
    PyBuffer_Release(&body);
    Py_RETURN_NONE;
  }
  if (PyObject_GetBuffer(data_object, &data, PyBUF_C_CONTIGUOUS) < 0) {
    PyBuffer_Release(&head);
    PyBuffer_Release(&body);
    return NULL;
  }
  unsigned long long request_id = PyLong_AsUnsignedLongLong(id_object); /* no wrapping */
  if (request_id == (unsigned long long)-1 && PyErr_Occurred()) {
    PyBuffer_Release(&head);
    PyBuffer_Release(&body);
    PyBuffer_Release(&data);
    return NULL;
  }
  uint8_t id[10];
  Py_ssize_t id_size = 0;
  do {
    id[id_size] = (uint8_t)(request_id & 0x7F);
    request_id >>= 7;
    if (request_id) id[id_size] |= 0x80;
    ++id_size;
  } while (request_id);
  PyObject* out = PyBytes_FromStringAndSize(NULL, head.len + id_size + body.len + data.len);
  if (out != NULL) {
    char* p = PyBytes_AS_STRING(out);
    memcpy(p, head.buf, head.len);
    memcpy(p += head.len, id, id_size);
    memcpy(p += id_size, body.buf, body.len);
    memcpy(p + body.len, data.buf, data.len);
  }
  PyBuffer_Release(&head);
  PyBuffer_Release(&body);
  PyBuffer_Release(&data);
  return out;
}

static PyMethodDef kMethods[] = {
    {"splice", Splice, METH_VARARGS,
     PyDoc_STR("splice(head, request_id, body, data, shape=None) -> head + varint(request_id) + "
               "body + data (C-contiguous buffers); with shape, None unless data is a native "
               "float32, C-contiguous numpy.ndarray of that shape")},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef kModule = {
    PyModuleDef_HEAD_INIT,
    .m_name = "atcsim._wire",
    .m_doc = PyDoc_STR("The client's compiled hot path: PackedReply decodes the common packed "
                       "reply, splice writes a step request."),
    .m_size = -1,
    .m_methods = kMethods,
};

PyMODINIT_FUNC PyInit__wire(void) {
  import_array();
  for (int f = 1; f <= 13; ++f) {
    if (metric_keys[f] == NULL &&
        (metric_keys[f] = PyUnicode_InternFromString(kMetricNames[f])) == NULL) {
      return NULL;
    }
  }
  if (PyType_Ready(&PackedReplyType) < 0) return NULL;
  PyObject* module = PyModule_Create(&kModule);
  if (module == NULL) return NULL;
  Py_INCREF(&PackedReplyType);
  if (PyModule_AddObject(module, "PackedReply", (PyObject*)&PackedReplyType) < 0) {
    Py_DECREF(&PackedReplyType);
    Py_DECREF(module);
    return NULL;
  }
  return module;
}
