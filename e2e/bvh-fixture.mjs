// A synthetic Mixamo-named BVH (Y-up, centimetres): a 10-s clip with every joint swinging, for style capture.
// `bias` adds a constant (degrees) to named rotation channels, e.g. `{ spineX: 25 }` bends the three spine joints
// about X: two clips with different biases are two different postures.
export function mixamoBvh(frames = 300, bias = {}) {
  const j = (name, off, body, ind) =>
    `${ind}JOINT mixamorig:${name}\n${ind}{\n${ind}  OFFSET ${off}\n${ind}  CHANNELS 3 Zrotation Xrotation Yrotation\n${body}${ind}}\n`;
  const end = (ind, off) => `${ind}End Site\n${ind}{\n${ind}  OFFSET ${off}\n${ind}}\n`;
  const arm = (s, x) =>
    j(`${s}Shoulder`, `${x * 4} 12 0`,
      j(`${s}Arm`, `${x * 10} 0 0`,
        j(`${s}ForeArm`, `${x * 26} 0 0`,
          j(`${s}Hand`, `${x * 24} 0 0`, end('          ', `${x * 8} 0 0`), '        '), '      '), '    '), '  ');
  const leg = (s, x) =>
    j(`${s}UpLeg`, `${x * 9} -6 0`,
      j(`${s}Leg`, '0 -42 0',
        j(`${s}Foot`, '0 -42 0',
          j(`${s}ToeBase`, '0 -7 11', end('        ', '0 0 5'), '      '), '    '), '  '), '  ');
  const spine = j('Spine', '0 10 0', j('Spine1', '0 12 0', j('Spine2', '0 12 0',
    j('Neck', '0 14 0', j('Head', '0 10 0', end('            ', '0 18 0'), '          '), '        ') +
    arm('Left', 1) + arm('Right', -1), '      '), '    '), '  ');
  const hierarchy = `HIERARCHY\nROOT mixamorig:Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n${spine}${leg('Left', 1)}${leg('Right', -1)}}\n`;
  const channels = (hierarchy.match(/CHANNELS (\d)/g) || []).reduce((n, c) => n + Number(c.split(' ')[1]), 0);
  const rows = [];
  for (let f = 0; f < frames; f++) {
    const values = new Array(channels).fill(0).map((_, c) => (c < 6 ? 0 : 12 * Math.sin(f * 0.21 + c * 0.7)));
    // Spine, Spine1, Spine2 follow the root: their Xrotation is their second channel (Z X Y order).
    for (const c of [7, 10, 13]) values[c] += bias.spineX ?? 0;
    values[1] = 98 + 2 * Math.sin(f * 0.42);
    values[2] = f * 1.2; // walks forward (+Z in the file), 36 cm/s
    rows.push(values.map((v) => v.toFixed(3)).join(' '));
  }
  return `${hierarchy}MOTION\nFrames: ${frames}\nFrame Time: 0.0333333\n${rows.join('\n')}\n`;
}
