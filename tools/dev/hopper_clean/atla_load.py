"""Read ATLA release checkpoints (zip or legacy torch.save) without torch."""
import io, pickle, struct, zipfile, sys
import numpy as np

class Holder:
    def __init__(self, *a, **k): pass
    def __setstate__(self, st):
        if isinstance(st, dict): self.__dict__.update(st)
        else: self.__dict__['_state'] = st

class FakeTensor:
    pass

def _rebuild_tensor_v2(storage, offset, size, stride, *rest):
    arr = storage
    if not isinstance(arr, np.ndarray): return None  # first (key-collecting) pass
    n = int(np.prod(size)) if len(size) else 1
    if len(size) == 0:
        return arr[offset:offset+1].reshape(())
    out = np.lib.stride_tricks.as_strided(arr[offset:], shape=tuple(size),
                                          strides=tuple(s*arr.itemsize for s in stride))
    return np.array(out)

def _rebuild_parameter(data, requires_grad, backward_hooks, *rest):
    return data

DT = {'FloatStorage': np.float32, 'DoubleStorage': np.float64, 'LongStorage': np.int64,
      'IntStorage': np.int32, 'ByteStorage': np.uint8, 'BoolStorage': np.bool_}

class _StorageType:
    def __init__(self, name): self.name = name

class U(pickle.Unpickler):
    def __init__(self, f, storages, **kw):
        super().__init__(f, **kw); self.storages = storages
    def find_class(self, mod, name):
        if mod == 'torch._utils' and name == '_rebuild_tensor_v2': return _rebuild_tensor_v2
        if mod == 'torch._utils' and name == '_rebuild_tensor': return _rebuild_tensor_v2
        if mod == 'torch._utils' and name == '_rebuild_parameter': return _rebuild_parameter
        if mod == 'torch' and name.endswith('Storage'): return _StorageType(name)
        if mod == 'collections' and name == 'OrderedDict':
            import collections; return collections.OrderedDict
        if mod.startswith('numpy') or mod in ('builtins', '__builtin__', 'copy_reg', 'copyreg', '_codecs'):
            try: return super().find_class(mod, name)
            except Exception: pass
        return type(name, (Holder,), {'__module__': mod})
    def persistent_load(self, pid):
        typ, stype, key, loc, size = pid[:5]
        return self.storages(key, stype)

def load(path):
    with open(path, 'rb') as fh: raw = fh.read()
    if raw[:2] == b'PK':
        z = zipfile.ZipFile(io.BytesIO(raw))
        names = z.namelist(); prefix = names[0].split('/')[0]
        def st(key, stype):
            return np.frombuffer(z.read(f'{prefix}/data/{key}'), dtype=DT[stype.name]).copy()
        return U(io.BytesIO(z.read(f'{prefix}/data.pkl')), st, encoding='latin1').load()
    f = io.BytesIO(raw)
    for _ in range(3): pickle.load(f)  # magic, protocol, sysinfo
    pending = {}
    def st(key, stype):
        pending.setdefault(key, [stype, None]); return pending[key]
    obj = U(f, st, encoding='latin1').load()
    keys = pickle.load(f, encoding='latin1')
    for k in keys:
        n = struct.unpack('<q', f.read(8))[0]
        stype = pending[k][0]
        dt = np.dtype(DT[stype.name])
        pending[k][1] = np.frombuffer(f.read(n*dt.itemsize), dtype=dt).copy()
    # re-unpickle now that storages are known
    f2 = io.BytesIO(raw)
    for _ in range(3): pickle.load(f2)
    return U(f2, lambda key, stype: pending[key][1], encoding='latin1').load()

if __name__ == '__main__':
    d = load(sys.argv[1])
    print(d.keys())
    for k, v in d['policy_model'].items(): print(k, v.shape, v.dtype)
    e = d['envs'][0]
    print(type(e), sorted(e.__dict__.keys()))
    sf = e.state_filter; print('state_filter', type(sf), sorted(sf.__dict__.keys()))
    rs = sf.rs; print('rs', sorted(rs.__dict__.keys()), rs._n)
    print('log_std', d['policy_model']['log_stdev'], np.exp(d['policy_model']['log_stdev']))
    print('env.env', type(e.env), getattr(e.env, '__dict__', {}).keys())
