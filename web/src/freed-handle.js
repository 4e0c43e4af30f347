// Calls on a freed core handle. wasm-bindgen's glue throws "null pointer passed to rust" before the core runs,
// which names neither the object nor the call; `guarded` wraps a handle so that such a call says which handle
// was used after free() and how. Plain JavaScript, so the Node tests check it on the WASM build.

const FREED = /null pointer passed to rust/;

/** Whether `value` is a wasm-bindgen handle (a class instance that owns core memory). */
function isHandle(value) {
  return value !== null && typeof value === 'object' && '__wbg_ptr' in value;
}

function explained(error, what) {
  const message = String(error && error.message !== undefined ? error.message : error);
  return FREED.test(message) ? new Error(`${what}: this object was used after free()`) : error;
}

/**
 * `handle` behind a proxy that rewrites the glue's freed-handle error into one naming `name` and the member
 * used; handles that its methods return are wrapped too. The proxy stays an instance of the handle's class, so
 * it can be passed back to the core.
 * @template {object} T
 * @param {T} handle
 * @param {string} [name]
 * @returns {T}
 */
export function guarded(handle, name = handle?.constructor?.name ?? 'handle') {
  if (!isHandle(handle)) return handle;
  return new Proxy(handle, {
    get(target, key) {
      let value;
      try {
        value = Reflect.get(target, key, target);
      } catch (e) {
        throw explained(e, `${name}.${String(key)}`);
      }
      if (typeof value !== 'function' || key === 'constructor') return value;
      return (...args) => {
        try {
          const out = value.apply(target, args);
          return isHandle(out) ? guarded(out) : out;
        } catch (e) {
          throw explained(e, `${name}.${String(key)}()`);
        }
      };
    },
  });
}
